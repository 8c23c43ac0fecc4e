"""Every number of the driving world, in one validated dataclass.

Coordinates: x runs along the road (m), y is lateral and positive to the left (m),
heading theta is counter-clockwise from the road direction (rad). The road is
two lanes wide and centred on y = 0, the line between the lanes (the "median"
the paper measures y from): the left lane's centre is at +lane_width/2, the
right lane's at -lane_width/2 and the road edges at +-lane_width.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, TypeVar

from hgd.errors import ConfigError

LANES = 2  # the paper's road; the observation (d_l, d_r) is defined for two lanes


@dataclass(frozen=True)
class WorldConfig:
    # road
    lane_width: float = 3.0
    road_length: float = 1000.0
    # stationary obstacle cars: every `obstacle_spacing` +- `obstacle_jitter` (uniform), lane at random
    obstacle_length: float = 4.0
    obstacle_width: float = 1.5
    obstacle_spacing: float = 30.0
    obstacle_jitter: float = 5.0
    first_obstacle_x: float = 40.0
    end_clearance: float = 30.0  # no obstacle this close to the end of the road
    # ego: kinematic bicycle; axle distances of a mid-size sedan (wheelbase 2.65 m)
    ego_length: float = 4.0
    ego_width: float = 1.5
    front_axle: float = 1.25  # centre of mass to front axle
    rear_axle: float = 1.40  # centre of mass to rear axle
    max_steering: float = 0.5  # rad; actions are clipped to +-max_steering
    max_speed: float = 10.0  # m/s; speed commands are clipped to [0, max_speed]
    speed_gain: float = 2.0  # 1/s; low-level speed controller a = gain * (command - speed)
    max_acceleration: float = 3.0  # m/s^2
    max_deceleration: float = 6.0  # m/s^2
    ego_start_x: float = 5.0
    initial_speed: float = 4.5
    # novice sensor: leading-obstacle distances beyond this read as this value ("nothing ahead")
    sensor_range: float = 50.0
    # simulation
    policy_frequency: float = 10.0  # Hz; one env step
    simulation_frequency: float = 20.0  # Hz; physics sub-steps, a multiple of policy_frequency
    time_limit: float = 300.0  # s; the episode is truncated after this
    terminate_on_collision: bool = False
    terminate_on_departure: bool = False
    offroad_limit: float = 5.0  # m beyond the road edge at which the episode ends (car is gone)
    collision_separation: float = 1.0  # s; renewed contact with the same car within this is one collision

    def __post_init__(self) -> None:
        positive = (
            "lane_width road_length obstacle_length obstacle_width obstacle_spacing ego_length "
            "ego_width front_axle rear_axle max_steering max_speed speed_gain max_acceleration "
            "max_deceleration sensor_range policy_frequency simulation_frequency time_limit "
            "offroad_limit collision_separation"
        ).split()
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"env.{name} must be a positive finite number, got {value!r}")
        for name in ("obstacle_jitter", "first_obstacle_x", "end_clearance", "ego_start_x", "initial_speed"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"env.{name} must be a non-negative finite number, got {value!r}")
        if self.obstacle_spacing - self.obstacle_jitter < self.obstacle_length + self.ego_length:
            raise ConfigError(
                "env.obstacle_spacing minus env.obstacle_jitter must leave room for a car between "
                f"obstacles (>= obstacle_length + ego_length = {self.obstacle_length + self.ego_length} m), "
                f"got {self.obstacle_spacing} - {self.obstacle_jitter}"
            )
        if self.obstacle_width > self.lane_width:
            raise ConfigError(f"env.obstacle_width {self.obstacle_width} is wider than env.lane_width {self.lane_width}")
        if self.ego_width > self.lane_width:
            raise ConfigError(f"env.ego_width {self.ego_width} is wider than env.lane_width {self.lane_width}")
        if self.initial_speed > self.max_speed:
            raise ConfigError(f"env.initial_speed {self.initial_speed} exceeds env.max_speed {self.max_speed}")
        if self.max_steering >= math.pi / 2:
            raise ConfigError(f"env.max_steering must be below pi/2 rad, got {self.max_steering}")
        ratio = self.simulation_frequency / self.policy_frequency
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                "env.simulation_frequency must be a whole multiple of env.policy_frequency, "
                f"got {self.simulation_frequency} / {self.policy_frequency}"
            )
        if self.ego_start_x >= self.road_length:
            raise ConfigError(f"env.ego_start_x {self.ego_start_x} is beyond env.road_length {self.road_length}")

    # derived geometry
    @property
    def half_width(self) -> float:
        """Distance from the median (y = 0) to either road edge."""
        return self.lane_width * LANES / 2

    @property
    def wheelbase(self) -> float:
        return self.front_axle + self.rear_axle

    @property
    def dt(self) -> float:
        """Duration of one env step (s)."""
        return 1.0 / self.policy_frequency

    @property
    def substeps(self) -> int:
        return round(self.simulation_frequency / self.policy_frequency)

    def lane_center(self, lane: int) -> float:
        """Lane 0 is the left lane (y > 0), lane 1 the right lane."""
        return self.lane_width / 2 if lane == 0 else -self.lane_width / 2


T = TypeVar("T")


def from_mapping(cls: type[T], values: Mapping[str, Any] | T | None, section: str) -> T:
    """Build a config dataclass from a mapping, naming any unknown key (typos stop here)."""
    if values is None:
        return cls()
    if isinstance(values, cls):
        return values
    if not isinstance(values, Mapping):
        raise ConfigError(f"{section} must be a mapping or {cls.__name__}, got {type(values).__name__}")
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown {section} setting(s): {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    return cls(**converted)


def as_dict(config: Any) -> dict[str, Any]:
    return dataclasses.asdict(config)
