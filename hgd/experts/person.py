"""A real person as the expert: their input device, their commands, their gate.

The paper's vehicle experiment: "the expert could retake control of the system by
turning the steering wheel and could revert control to the novice by pressing a
button". Here:

- an input device (KeyboardInput, JoystickInput) reads pygame's input once per step
  into a Command: a steering angle, a speed command, a "takeover" intent (the wheel is
  past its dead band, or the takeover key/button is held) and a "hand back" press;
- PersonExpert is the Expert protocol of hgd.algorithms.rollout (like SimulatedHuman):
  act() returns what the person commands now, whether or not it is executed;
- PersonGate is HG-DAgger's gate for a person: the expert is in control from the step
  the takeover intent begins (takeover=True on that step) until the hand-back press,
  and labels only while in control. BC and DAgger reuse ExpertOnlyGate and CoinFlipGate
  (make_person_gate); FailSafeGate around any of them gives the car to the person's
  stop command once their device is lost.

Speed works like cruise control: the speed keys (or pedals, or buttons) raise or lower
the speed command at `speed_rate` m/s per second and it holds when released; each
rollout starts at `cruise_speed`. Steering: the keyboard's steering keys turn a virtual
wheel at `steer_rate` and it re-centres at `center_rate` when released; a joystick's or
wheel's axis is the steering angle (scaled, optionally inverted).

A joystick unplugged mid-session (a JOYDEVICEREMOVED event for it, get_init() turning
false, or pygame.error on a read) makes the device `lost`: from then on its command is
"slow to a stop" (steering 0, the speed command falling at `stop_rate` m/s per second
to 0) and hgd.interactive ends the session once the car has stopped.

Devices track pygame events themselves (KEYDOWN/KEYUP, JOYBUTTONDOWN, JOYDEVICEREMOVED
via handle_event), so scripted events drive them under SDL_VIDEODRIVER=dummy, where
pygame.key.get_pressed() cannot be faked; a JoystickInput reads any object with
get_axis/get_button/get_init (a pygame Joystick, or a fake in tests).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, fields
from typing import Any, NamedTuple, Protocol

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame

from hgd.algorithms.gates import CoinFlipGate, Decision, ExpertOnlyGate, Gate
from hgd.errors import ConfigError, HgdError
from hgd.world.layout import Layout

PERSON_KINDS = ("keyboard", "joystick")


class InputLost(HgdError):
    """The person's input device cannot be used (absent at start)."""


# -- configuration ---------------------------------------------------------------------
def _check(config: Any, section: str) -> None:
    """Shared range checks: every float finite, ranges ordered, dead band in [0, 1)."""
    for f in fields(config):
        value = getattr(config, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{section}.{f.name} must be finite, got {value!r}")
    for name in ("steering_range", "steer_rate", "center_rate", "speed_rate", "stop_rate"):
        value = getattr(config, name, 1.0)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
            raise ConfigError(f"{section}.{name} must be a positive number, got {value!r}")
    if not 0.0 <= config.dead_band < 1.0:
        raise ConfigError(f"{section}.dead_band must lie in [0, 1) (a fraction of steering_range), got {config.dead_band!r}")
    speed_range = tuple(config.speed_range)
    if len(speed_range) != 2 or not 0.0 <= speed_range[0] < speed_range[1]:
        raise ConfigError(f"{section}.speed_range must be [low, high] with 0 <= low < high, got {list(speed_range)!r}")
    if not speed_range[0] <= config.cruise_speed <= speed_range[1]:
        raise ConfigError(f"{section}.cruise_speed {config.cruise_speed!r} lies outside speed_range {list(speed_range)!r}")


def _key_code(name: Any, field: str) -> int:
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{field} must be a pygame key name such as 'left' or 'space', got {name!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # key_code works before pygame.init() but warns
        try:
            return pygame.key.key_code(name)
        except ValueError:
            raise ConfigError(f"{field}: unknown key name {name!r} (pygame key names: 'left', 'a', 'space', "
                              "'return', 'left shift', ...)") from None


@dataclass(frozen=True)
class KeyboardConfig:
    """Keys (pygame key names) and the virtual wheel and cruise speed they drive."""

    KEYS = ("steer_left", "steer_right", "faster", "slower", "takeover", "handback", "start")  # not a field

    steer_left: str = "left"
    steer_right: str = "right"
    faster: str = "up"
    slower: str = "down"
    takeover: str = "t"  # take control without steering
    handback: str = "space"  # give control back to the novice
    start: str = "return"  # start the next rollout at the prompt
    steering_range: float = 0.4  # rad at full lock (the world clips to env.max_steering)
    steer_rate: float = 1.0  # rad/s while a steering key is held
    center_rate: float = 2.0  # rad/s back to straight when no steering key is held
    dead_band: float = 0.1  # fraction of steering_range: steering beyond it is a takeover
    cruise_speed: float = 4.5  # m/s: the speed command at the start of each rollout
    speed_range: tuple[float, float] = (0.0, 8.0)  # m/s
    speed_rate: float = 2.0  # m/s per s while a speed key is held

    def __post_init__(self) -> None:
        section = "expert.input"
        codes = self.codes(section)
        seen: dict[int, str] = {}
        for name, code in codes.items():
            if code in seen:
                raise ConfigError(f"{section}.{name} and {section}.{seen[code]} are the same key {getattr(self, name)!r}")
            if code == pygame.K_ESCAPE:
                raise ConfigError(f"{section}.{name}: 'escape' is reserved for quitting the session")
            seen[code] = name
        _check(self, section)

    def codes(self, section: str = "expert.input") -> dict[str, int]:
        """pygame key code of each action."""
        return {name: _key_code(getattr(self, name), f"{section}.{name}") for name in self.KEYS}


@dataclass(frozen=True)
class JoystickConfig:
    """A joystick, gamepad or steering wheel with pedals: which axis and button does what."""

    device: int = 0  # pygame joystick index
    steering_axis: int = 0
    steering_scale: float = 1.0  # axis value x scale, clipped to [-1, 1], is the fraction of steering_range
    invert_steering: bool = True  # most devices report right as +1; hgd's steering is positive to the left
    steering_range: float = 0.4  # rad at full deflection
    dead_band: float = 0.05  # fraction of full deflection: beyond it the person takes over
    throttle_axis: int | None = None  # a pedal raising the speed command (None: no pedal)
    brake_axis: int | None = None  # a pedal lowering it
    pedal_released: float = 1.0  # pedal axis value at rest
    pedal_pressed: float = -1.0  # pedal axis value fully pressed
    faster_button: int | None = None
    slower_button: int | None = None
    takeover_button: int | None = None  # take control without steering (None: the wheel only)
    handback_button: int = 0  # give control back to the novice
    cruise_speed: float = 4.5  # m/s: the speed command at the start of each rollout
    speed_range: tuple[float, float] = (0.0, 8.0)  # m/s
    speed_rate: float = 2.0  # m/s per s at full pedal or while a speed button is held
    stop_rate: float = 2.0  # m/s per s: the speed command's fall to 0 once the device is lost

    def __post_init__(self) -> None:
        section = "expert.input"
        for name in ("device", "steering_axis", "handback_button", "throttle_axis", "brake_axis",
                     "faster_button", "slower_button", "takeover_button"):
            value = getattr(self, name)
            if value is None and name not in ("device", "steering_axis", "handback_button"):
                continue
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ConfigError(f"{section}.{name} must be a non-negative integer index, got {value!r}")
        axes = [(n, getattr(self, n)) for n in ("steering_axis", "throttle_axis", "brake_axis") if getattr(self, n) is not None]
        buttons = [(n, getattr(self, n)) for n in ("handback_button", "takeover_button", "faster_button", "slower_button")
                   if getattr(self, n) is not None]
        for group in (axes, buttons):
            seen: dict[int, str] = {}
            for name, index in group:
                if index in seen:
                    raise ConfigError(f"{section}.{name} and {section}.{seen[index]} are the same index {index}")
                seen[index] = name
        if not isinstance(self.steering_scale, (int, float)) or self.steering_scale == 0:
            raise ConfigError(f"{section}.steering_scale must be a non-zero number, got {self.steering_scale!r}")
        if self.pedal_released == self.pedal_pressed:
            raise ConfigError(f"{section}.pedal_released and pedal_pressed must differ, both are {self.pedal_pressed!r}")
        _check(self, section)


# -- commands and devices ----------------------------------------------------------------
class Command(NamedTuple):
    steering: float  # rad, positive to the left
    speed: float  # m/s
    takeover: bool  # the person means to take control: wheel past the dead band, or the takeover key held
    handback: bool  # the hand-back key/button was pressed since the last read


class InputDevice(Protocol):
    kind: str
    lost: str | None  # why the device can no longer be used (None while it works)

    def reset(self) -> None: ...

    def handle_event(self, event: Any) -> None: ...

    def is_start(self, event: Any) -> bool: ...

    def read(self, dt: float) -> Command: ...

    def hints(self) -> str: ...


class _CruiseSpeed:
    """The speed command: raised/lowered at a rate, held otherwise, clipped to its range."""

    def __init__(self, cruise: float, speed_range: tuple[float, float], rate: float) -> None:
        self.cruise, self.low, self.high, self.rate = cruise, speed_range[0], speed_range[1], rate
        self.value = cruise

    def reset(self) -> None:
        self.value = self.cruise

    def update(self, push: float, dt: float) -> float:
        """push in [-1, 1]: the fraction of the full rate, up (+) or down (-)."""
        self.value = min(max(self.value + push * self.rate * dt, self.low), self.high)
        return self.value


class KeyboardInput:
    """Steering and speed keys, a takeover key and a hand-back key (events tracked here)."""

    kind = "keyboard"

    def __init__(self, config: KeyboardConfig | None = None) -> None:
        self.config = config or KeyboardConfig()
        self._codes = self.config.codes()
        self._held: set[int] = set()
        self._pressed: set[int] = set()  # KEYDOWNs since the last read (a tap shorter than a step counts)
        self.lost: str | None = None
        self._speed = _CruiseSpeed(self.config.cruise_speed, self.config.speed_range, self.config.speed_rate)
        self.reset()

    def reset(self) -> None:
        self._wheel = 0.0  # fraction of steering_range
        self._speed.reset()
        self._pressed.clear()

    def handle_event(self, event: Any) -> None:
        if event.type == pygame.KEYDOWN:
            self._held.add(event.key)
            self._pressed.add(event.key)
        elif event.type == pygame.KEYUP:
            self._held.discard(event.key)
        elif event.type == pygame.WINDOWFOCUSLOST:  # no KEYUP will come for keys held now
            self._held.clear()
            self._pressed.clear()

    def is_start(self, event: Any) -> bool:
        return event.type == pygame.KEYDOWN and event.key == self._codes["start"]

    def _down(self, name: str) -> bool:
        code = self._codes[name]
        return code in self._held or code in self._pressed

    def read(self, dt: float) -> Command:
        c = self.config
        turn = self._down("steer_left") - self._down("steer_right")
        if turn:
            self._wheel = min(max(self._wheel + turn * c.steer_rate / c.steering_range * dt, -1.0), 1.0)
        else:
            step = c.center_rate / c.steering_range * dt
            self._wheel = 0.0 if abs(self._wheel) <= step else self._wheel - math.copysign(step, self._wheel)
        speed = self._speed.update(self._down("faster") - self._down("slower"), dt)
        takeover = abs(self._wheel) > c.dead_band or self._down("takeover")
        handback = self._codes["handback"] in self._pressed
        self._pressed.clear()
        return Command(self._wheel * c.steering_range, speed, takeover, handback)

    def hints(self) -> str:
        c = self.config
        return (f"{c.steer_left}/{c.steer_right}: steer (takes over)   {c.faster}/{c.slower}: speed   "
                f"{c.takeover}: take over   {c.handback}: hand back   esc: quit")


class JoystickLike(Protocol):
    def get_axis(self, index: int) -> float: ...

    def get_button(self, index: int) -> bool: ...

    def get_init(self) -> bool: ...


class JoystickInput:
    """A joystick or steering wheel (+ pedals): the steering axis, speed pedals/buttons, buttons."""

    kind = "joystick"

    def __init__(self, config: JoystickConfig | None, joystick: JoystickLike) -> None:
        self.config = config = config or JoystickConfig()
        self.joystick = joystick
        self.name = str(_call(joystick, "get_name", "joystick"))
        self.instance_id = _call(joystick, "get_instance_id", None)
        for suffix, count, plural in (("_axis", _call(joystick, "get_numaxes", None), "axes"),
                                      ("_button", _call(joystick, "get_numbuttons", None), "buttons")):
            for f in fields(config):
                index = getattr(config, f.name)
                if f.name.endswith(suffix) and None not in (index, count) and index >= count:
                    raise ConfigError(f"expert.input.{f.name}={index} but {self.name!r} has {count} {plural} "
                                      f"(indices 0..{count - 1})")
        self.lost: str | None = None
        self._speed = _CruiseSpeed(config.cruise_speed, config.speed_range, config.speed_rate)
        self._previous: dict[int, bool] = {}
        self._pressed: set[int] = set()
        self.reset()

    @classmethod
    def open(cls, config: JoystickConfig | None = None) -> JoystickInput:
        """The pygame joystick at config.device (pygame's joystick module is initialised here)."""
        config = config or JoystickConfig()
        pygame.joystick.init()
        count = pygame.joystick.get_count()
        if config.device >= count:
            raise InputLost(f"no joystick at expert.input.device={config.device} ({count} connected): plug in a "
                            "joystick or steering wheel, or use expert=keyboard")
        joystick = pygame.joystick.Joystick(config.device)
        joystick.init()
        return cls(config, joystick)

    def reset(self) -> None:
        self._speed.reset()
        self._pressed.clear()

    def _lose(self, why: str) -> None:
        if self.lost is None:
            self.lost = why

    def handle_event(self, event: Any) -> None:
        if event.type == pygame.JOYDEVICEREMOVED and self._ours(event, removal=True):
            self._lose(f"joystick {self.name!r} was unplugged")
        elif event.type == pygame.JOYBUTTONDOWN and self._ours(event):
            self._pressed.add(event.button)

    def _ours(self, event: Any, removal: bool = False) -> bool:
        """Is the event about this device? (A removal naming no device, or a device without an
        instance id, counts: better to stop the car than to drive on without a person.)"""
        which = getattr(event, "instance_id", None)
        if which is None or self.instance_id is None:
            return removal or which is None
        return which == self.instance_id

    def is_start(self, event: Any) -> bool:
        return event.type == pygame.JOYBUTTONDOWN and self._ours(event)

    def _button(self, index: int | None) -> tuple[bool, bool]:
        """(held now, pressed since the last read) of a button; None is never pressed."""
        if index is None:
            return False, False
        held = bool(self.joystick.get_button(index))
        pressed = index in self._pressed or (held and not self._previous.get(index, False))
        self._previous[index] = held
        return held, pressed

    def _pedal(self, index: int | None) -> float:
        if index is None:
            return 0.0
        c = self.config
        value = (self.joystick.get_axis(index) - c.pedal_released) / (c.pedal_pressed - c.pedal_released)
        return min(max(value, 0.0), 1.0)

    def read(self, dt: float) -> Command:
        c = self.config
        if self.lost is None:
            try:
                if not self.joystick.get_init():
                    self._lose(f"joystick {self.name!r} is no longer attached")
                else:
                    raw = self.joystick.get_axis(c.steering_axis) * c.steering_scale
                    wheel = min(max(-raw if c.invert_steering else raw, -1.0), 1.0)
                    faster, _ = self._button(c.faster_button)
                    slower, _ = self._button(c.slower_button)
                    takeover_held, takeover_pressed = self._button(c.takeover_button)
                    _, handback = self._button(c.handback_button)
                    push = self._pedal(c.throttle_axis) - self._pedal(c.brake_axis) + faster - slower
                    speed = self._speed.update(min(max(push, -1.0), 1.0), dt)
                    self._pressed.clear()
                    takeover = abs(wheel) > c.dead_band or takeover_held or takeover_pressed
                    return Command(wheel * c.steering_range, speed, takeover, handback)
            except pygame.error as exc:
                self._lose(f"joystick {self.name!r} stopped answering ({exc})")
        # lost: slow to a stop, wheel straight
        self._speed.value = max(self._speed.value - c.stop_rate * dt, 0.0)
        return Command(0.0, self._speed.value, False, False)

    def hints(self) -> str:
        c = self.config
        takeover = f"   button {c.takeover_button}: take over" if c.takeover_button is not None else ""
        return f"wheel past the dead band: take over{takeover}   button {c.handback_button}: hand back   esc: quit"


def _call(obj: Any, method: str, default: Any) -> Any:
    fn = getattr(obj, method, None)
    return fn() if callable(fn) else default


def make_input(config: KeyboardConfig | JoystickConfig) -> KeyboardInput | JoystickInput:
    if isinstance(config, KeyboardConfig):
        return KeyboardInput(config)
    if isinstance(config, JoystickConfig):
        return JoystickInput.open(config)
    raise ConfigError(f"expert.input must be a KeyboardConfig or JoystickConfig, got {type(config).__name__}")


def default_input(kind: str) -> KeyboardConfig | JoystickConfig:
    if kind == "keyboard":
        return KeyboardConfig()
    if kind == "joystick":
        return JoystickConfig()
    raise ConfigError(f"expert.kind {kind!r} is not a person's device (known: {', '.join(PERSON_KINDS)})")


# -- the person as the Expert, and their gates -------------------------------------------
class PersonExpert:
    """The Expert protocol over a person's input device.

    act() reads the device once per step and returns the person's command, whether or
    not it will be executed (under HG-DAgger the person watches the novice and steers
    only to take over). `command` is the last read, for the gate and the overlay.
    """

    def __init__(self, device: InputDevice, dt: float) -> None:
        self.device = device
        self.dt = dt
        self.executed = False
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.device.reset()
        self.command = Command(0.0, getattr(self.device.config, "cruise_speed", 0.0), False, False)

    def act(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[float, float]:
        self.command = self.device.read(self.dt)
        return self.command.steering, self.command.speed

    def feedback(self, executed: bool) -> None:
        self.executed = executed

    @property
    def stopping(self) -> bool:
        """The device is lost: the person's command is now 'slow to a stop'."""
        return self.device.lost is not None


class PersonGate:
    """HG-DAgger with a person: the novice drives until the person's takeover intent begins
    (wheel out of its dead band, or the takeover key/button); the person then drives, every
    step labelled, until they press hand back. A takeover needs the intent to begin anew:
    handing back with the wheel still turned does not retake control at once.

    Reads the command PersonExpert.act read this step (collect calls act before decide).
    """

    needs_novice = True

    def __init__(self, expert: PersonExpert) -> None:
        self.expert = expert
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._intent = False

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        command = self.expert.command
        takeover = not self.in_control and command.takeover and not self._intent
        self._intent = command.takeover
        if takeover:
            self.in_control = True
        elif self.in_control and command.handback:
            self.in_control = False
        return Decision(self.in_control, self.in_control, takeover, self.in_control)


class FailSafeGate:
    """Any method's gate, until the person's device is lost: from then on the person's
    command (slow to a stop) is executed, unlabelled, whatever the method would do."""

    def __init__(self, inner: Gate, expert: PersonExpert) -> None:
        self.inner = inner
        self.expert = expert
        self.needs_novice = inner.needs_novice

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        decision = self.inner.decide(state, layout)
        if self.expert.stopping:
            return Decision(True, False, False, True)
        return decision


def make_person_gate(method: str, expert: PersonExpert, beta: float | None = None) -> FailSafeGate:
    """bc: the person drives throughout; dagger: a coin with P(person) = beta picks the executed
    action, every step labelled; hgdagger: PersonGate."""
    if method == "bc":
        inner: Gate = ExpertOnlyGate()
    elif method == "dagger":
        if beta is None:
            raise ConfigError("dagger needs beta for a person's session")
        inner = CoinFlipGate(beta)
    elif method == "hgdagger":
        inner = PersonGate(expert)
    else:
        raise ConfigError(f"unknown method {method!r} (known: bc, dagger, hgdagger)")
    return FailSafeGate(inner, expert)
