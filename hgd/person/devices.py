"""A real person's input device: a keyboard, or a joystick or steering wheel (+ pedals).

The paper's vehicle experiment: "the expert could retake control of the system by
turning the steering wheel and could revert control to the novice by pressing a
button". Here an input device (KeyboardInput, JoystickInput) reads pygame's input once
per step into a Command: a steering angle, a speed command, a "takeover" intent (the
wheel is past its dead band, or the takeover key/button is held) and a "hand back"
press. Their mappings are hgd.person.config's KeyboardConfig and JoystickConfig; the
person as the rollout loop's expert is hgd.person.expert.PersonExpert.

Speed works like cruise control: the speed keys (or pedals, or buttons) raise or lower
the speed command at `speed_rate` m/s per second and it holds when released; each
rollout starts at `cruise_speed`. Steering: the keyboard's steering keys turn a virtual
wheel at `steer_rate` and it re-centres at `center_rate` when released; a joystick's or
wheel's axis is the steering angle (scaled, optionally inverted).

A joystick unplugged mid-session (a JOYDEVICEREMOVED event for it, get_init() turning
false, or pygame.error on a read) makes the device `lost`: from then on its command is
"slow to a stop" (steering 0, the speed command falling at `stop_rate` m/s per second
to 0) and the session (hgd.person.window) ends once the car has stopped.

Devices track pygame events themselves (KEYDOWN/KEYUP, JOYBUTTONDOWN, JOYDEVICEREMOVED
via handle_event), so scripted events drive them under SDL_VIDEODRIVER=dummy, where
pygame.key.get_pressed() cannot be faked; a JoystickInput reads any object with
get_axis/get_button/get_init (a pygame Joystick, or a fake in tests).
"""

from __future__ import annotations

import math
import os
from dataclasses import fields
from typing import Any, NamedTuple, Protocol

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame

from hgd.errors import ConfigError, HgdError
from hgd.person.config import JoystickConfig, KeyboardConfig


class InputLost(HgdError):
    """The person's input device cannot be used (absent at start)."""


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
                            "joystick or steering wheel, or choose another device index or the keyboard")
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
