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
from dataclasses import dataclass, fields
from typing import Any

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame

from hgd.errors import ConfigError

PERSON_KINDS = ("keyboard", "joystick")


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


def default_input(kind: str) -> KeyboardConfig | JoystickConfig:
    if kind == "keyboard":
        return KeyboardConfig()
    if kind == "joystick":
        return JoystickConfig()
    raise ConfigError(f"expert.kind {kind!r} is not a person's device (known: {', '.join(PERSON_KINDS)})")


@dataclass(frozen=True)
class SessionConfig:
    realtime: bool = True  # pace at env.policy_frequency; false runs as fast as the machine can (tests)
    wait_for_start: bool = True  # before each rollout, wait for the start key or a joystick button
    stop_speed: float = 0.1  # m/s: once the device is lost, the session ends when the car is this slow
    stop_timeout: float = 15.0  # s (of driving): ... or this long after the loss, whichever comes first
    doubt_range: tuple[float, float] = (1e-6, 1.0)  # the doubt bar's ends; log scale (doubts span decades)
    threshold: float | None = None  # tau, marked on the doubt bar (e.g. a fitted ThresholdFit's tau)

    def __post_init__(self) -> None:
        for name in ("stop_speed", "stop_timeout"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"expert.session.{name} must be a positive number, got {value!r}")
        low, high = (tuple(self.doubt_range) + (0.0, 0.0))[:2]
        if len(self.doubt_range) != 2 or not 0 < low < high or not math.isfinite(high):
            raise ConfigError(f"expert.session.doubt_range must be [low, high] with 0 < low < high, got {list(self.doubt_range)!r}")
        if self.threshold is not None and not (math.isfinite(self.threshold) and self.threshold >= 0):
            raise ConfigError(f"expert.session.threshold must be a non-negative number or null, got {self.threshold!r}")
