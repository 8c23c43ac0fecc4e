"""What a person's session is configured by: their input device's mapping and the window's settings.

KeyboardConfig and JoystickConfig map keys, axes and buttons to steering, speed,
takeover and hand back (see hgd.person.devices for how each is read); SessionConfig
sets the session window's pacing and its doubt bar (hgd.person.window). Key names are
pygame's, checked here so a typo stops before a window opens.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from typing import Any

from hgd.errors import ConfigError
from hgd.validate import Range, check_number, check_ranges, number

PERSON_KINDS = ("keyboard", "joystick")


# Ranges (hgd.validate): speeds up to env.max_speed's bound, rates up to 1000 per s, device indices
# up to 1023 (pygame numbers a device's axes and buttons from 0)
SPEEDS = Range(0, 100)  # m/s
MAX_RATE = 1000
MAX_INDEX = 1023


def _check(config: Any, section: str) -> None:
    """Shared checks: every number in its range, speed_range ordered, the cruise speed inside it."""
    check_ranges(config, section)
    speed_range = tuple(config.speed_range)
    for i, value in enumerate(speed_range):
        check_number(f"{section}.speed_range[{i}]", value, SPEEDS)
    if len(speed_range) != 2 or not 0.0 <= speed_range[0] < speed_range[1]:
        raise ConfigError(f"{section}.speed_range must be [low, high] with 0 <= low < high, got {list(speed_range)!r}")
    if not speed_range[0] <= config.cruise_speed <= speed_range[1]:
        raise ConfigError(f"{section}.cruise_speed {config.cruise_speed!r} lies outside speed_range {list(speed_range)!r}")


def _pygame() -> Any:
    """pygame, imported when a key name is checked (a stage without a person never loads it)."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    return pygame


def _key_code(name: Any, field: str) -> int:
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{field} must be a pygame key name such as 'left' or 'space', got {name!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # key_code works before pygame.init() but warns
        try:
            return _pygame().key.key_code(name)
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
    # rad at full lock, (0, pi/2] (the world clips to env.max_steering)
    steering_range: float = number(0.4, 0, math.pi / 2, low_open=True)
    steer_rate: float = number(1.0, 0, MAX_RATE, low_open=True)  # rad/s, (0, 1000], while a steering key is held
    # rad/s, (0, 1000], back to straight when no steering key is held
    center_rate: float = number(2.0, 0, MAX_RATE, low_open=True)
    # [0, 1), fraction of steering_range: steering beyond it is a takeover
    dead_band: float = number(0.1, 0, 1, high_open=True)
    # m/s, [0, 100] and in speed_range: the speed command at the start of each rollout
    cruise_speed: float = number(4.5, 0, 100)
    speed_range: tuple[float, float] = (0.0, 8.0)  # m/s, 0 <= low < high <= 100
    speed_rate: float = number(2.0, 0, MAX_RATE, low_open=True)  # m/s per s, (0, 1000], while a speed key is held

    def __post_init__(self) -> None:
        section = "expert.input"
        codes = self.codes(section)
        seen: dict[int, str] = {}
        for name, code in codes.items():
            if code in seen:
                raise ConfigError(f"{section}.{name} and {section}.{seen[code]} are the same key {getattr(self, name)!r}")
            if code == _pygame().K_ESCAPE:
                raise ConfigError(f"{section}.{name}: 'escape' is reserved for quitting the session")
            seen[code] = name
        _check(self, section)

    def codes(self, section: str = "expert.input") -> dict[str, int]:
        """pygame key code of each action."""
        return {name: _key_code(getattr(self, name), f"{section}.{name}") for name in self.KEYS}


@dataclass(frozen=True)
class JoystickConfig:
    """A joystick, gamepad or steering wheel with pedals: which axis and button does what."""

    # every index (device, axis, button) lies in [0, 1023]
    device: int = number(0, 0, MAX_INDEX)  # [0, 1023], pygame joystick index
    steering_axis: int = number(0, 0, MAX_INDEX)  # [0, 1023]
    # [-1000, 1000], not 0: axis value x scale, clipped to [-1, 1], is the fraction of steering_range
    steering_scale: float = number(1.0, -1000, 1000)
    invert_steering: bool = True  # most devices report right as +1; hgd's steering is positive to the left
    steering_range: float = number(0.4, 0, math.pi / 2, low_open=True)  # rad at full deflection, (0, pi/2]
    # [0, 1), fraction of full deflection: beyond it the person takes over
    dead_band: float = number(0.05, 0, 1, high_open=True)
    throttle_axis: int | None = number(None, 0, MAX_INDEX)  # [0, 1023]: a pedal raising the speed command (None: no pedal)
    brake_axis: int | None = number(None, 0, MAX_INDEX)  # [0, 1023] or None: a pedal lowering it
    pedal_released: float = number(1.0, -1, 1)  # pedal axis value at rest, [-1, 1] (pygame's axis range)
    pedal_pressed: float = number(-1.0, -1, 1)  # pedal axis value fully pressed, [-1, 1]
    faster_button: int | None = number(None, 0, MAX_INDEX)  # [0, 1023] or None
    slower_button: int | None = number(None, 0, MAX_INDEX)  # [0, 1023] or None
    # [0, 1023]: take control without steering (None: the wheel only)
    takeover_button: int | None = number(None, 0, MAX_INDEX)
    handback_button: int = number(0, 0, MAX_INDEX)  # [0, 1023]: give control back to the novice
    # m/s, [0, 100] and in speed_range: the speed command at the start of each rollout
    cruise_speed: float = number(4.5, 0, 100)
    speed_range: tuple[float, float] = (0.0, 8.0)  # m/s, 0 <= low < high <= 100
    # m/s per s, (0, 1000], at full pedal or while a speed button is held
    speed_rate: float = number(2.0, 0, MAX_RATE, low_open=True)
    # m/s per s, (0, 1000]: the speed command's fall to 0 once the device is lost
    stop_rate: float = number(2.0, 0, MAX_RATE, low_open=True)

    def __post_init__(self) -> None:
        section = "expert.input"
        check_ranges(self, section)  # the indices, before they are compared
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


def input_type(kind: str) -> type[KeyboardConfig] | type[JoystickConfig]:
    """The settings class of a person's device kind (without building one: that checks key names)."""
    if kind == "keyboard":
        return KeyboardConfig
    if kind == "joystick":
        return JoystickConfig
    raise ConfigError(f"expert.kind {kind!r} is not a person's device (known: {', '.join(PERSON_KINDS)})")


def default_input(kind: str) -> KeyboardConfig | JoystickConfig:
    return input_type(kind)()


@dataclass(frozen=True)
class SessionConfig:
    realtime: bool = True  # pace at env.policy_frequency; false runs as fast as the machine can (tests)
    wait_for_start: bool = True  # before each rollout (under how the last one ended), wait for the start key or a
    # joystick button; at the end, wait for any key before closing the window
    # m/s, (0, 100]: once the device is lost, the session ends when the car is this slow
    stop_speed: float = number(0.1, 0, 100, low_open=True)
    # s (of driving), (0, one day]: ... or this long after the loss, whichever comes first
    stop_timeout: float = number(15.0, 0, 86_400, low_open=True)
    doubt_range: tuple[float, float] = (1e-6, 1.0)  # the doubt bar's ends; log scale (doubts span decades)
    # tau, [0, 1e6] or None, marked on the doubt bar (e.g. a fitted ThresholdFit's tau)
    threshold: float | None = number(None, 0, 1_000_000)
    show_threshold: bool = True  # false: no tau on the doubt bar, whatever `threshold` says

    def __post_init__(self) -> None:
        check_ranges(self, "expert.session")
        low, high = (tuple(self.doubt_range) + (0.0, 0.0))[:2]
        if len(self.doubt_range) != 2 or not 0 < low < high or not math.isfinite(high):
            raise ConfigError(f"expert.session.doubt_range must be [low, high] with 0 < low < high, got {list(self.doubt_range)!r}")
        if not isinstance(self.show_threshold, bool):
            raise ConfigError(f"expert.session.show_threshold must be true or false, got {self.show_threshold!r}")
