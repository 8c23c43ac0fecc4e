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
from dataclasses import dataclass, fields
from typing import Any

from hgd.errors import ConfigError
from hgd.validate import check_ranges, number

LANES = 2  # the paper's road; the observation (d_l, d_r) is defined for two lanes

# Limits on what one reset or one episode may cost; the fields' bounds below follow from them.
MAX_OBSTACLES = 100_000  # obstacles one road may hold: random_layout draws every one at each reset (~1 s)
MAX_SUBSTEPS = 1_000  # physics sub-steps per env step (simulation_frequency / policy_frequency)
MAX_EPISODE_SUBSTEPS = 10_000_000  # physics sub-steps per episode (time_limit * simulation_frequency):
# a car that stands still never reaches the road's end, so the time limit is what ends its episode


def _number(default: float, low: float, high: float, *, low_open: bool = True) -> Any:
    """A number field with its range, (low, high] (low_open) or [low, high], checked by WorldConfig."""
    return number(default, low, high, low_open=low_open)


@dataclass(frozen=True)
class WorldConfig:
    # Every number has a range (checked in __post_init__; a bool is not a number): the ranges are
    # generous for the geometry, and tight enough where a size drives memory or time.
    # road
    lane_width: float = _number(3.0, 0, 20)  # m, (0, 20]: beyond any real lane
    # m, (0, 100 km]: a road's obstacles are drawn at every reset (and at most MAX_OBSTACLES of them):
    # 100 km is 100x the paper's road and resets in milliseconds; 1e9 m would build its road without end
    road_length: float = _number(1000.0, 0, 100_000)
    # stationary obstacle cars: every `obstacle_spacing` +- `obstacle_jitter` (uniform), lane at random;
    # spacing - jitter >= obstacle_length + ego_length, so a car fits between two obstacles
    obstacle_length: float = _number(4.0, 0.1, 50, low_open=False)  # m, [0.1, 50]: >= 0.1 m bounds the obstacle count
    obstacle_width: float = _number(1.5, 0.1, 20, low_open=False)  # m, [0.1, 20], and <= lane_width
    obstacle_spacing: float = _number(30.0, 0, 100_000)  # m, (0, 100 km]
    obstacle_jitter: float = _number(5.0, 0, 100_000, low_open=False)  # m, [0, 100 km]
    first_obstacle_x: float = _number(40.0, 0, 100_000, low_open=False)  # m, [0, 100 km]
    end_clearance: float = _number(30.0, 0, 100_000, low_open=False)  # m, [0, 100 km]: no obstacle this close to the end of the road
    # ego: kinematic bicycle; axle distances of a mid-size sedan (wheelbase 2.65 m)
    ego_length: float = _number(4.0, 0.1, 50, low_open=False)  # m, [0.1, 50]: >= 0.1 m bounds the obstacle count
    ego_width: float = _number(1.5, 0.1, 20, low_open=False)  # m, [0.1, 20], and <= lane_width
    front_axle: float = _number(1.25, 0, 50)  # m, (0, 50]: centre of mass to front axle
    rear_axle: float = _number(1.40, 0, 50)  # m, (0, 50]: centre of mass to rear axle
    max_steering: float = _number(0.5, 0, math.pi / 2)  # rad, (0, pi/2); actions are clipped to +-max_steering
    max_speed: float = _number(10.0, 0, 100)  # m/s, (0, 100]; speed commands are clipped to [0, max_speed]
    speed_gain: float = _number(2.0, 0, 1000)  # 1/s, (0, 1000]; low-level speed controller a = gain * (command - speed)
    max_acceleration: float = _number(3.0, 0, 1000)  # m/s^2, (0, 1000]
    max_deceleration: float = _number(6.0, 0, 1000)  # m/s^2, (0, 1000]
    ego_start_x: float = _number(5.0, 0, 100_000, low_open=False)  # m, [0, road_length)
    initial_speed: float = _number(4.5, 0, 100, low_open=False)  # m/s, [0, max_speed]
    # novice sensor: leading-obstacle distances beyond this read as this value ("nothing ahead")
    sensor_range: float = _number(50.0, 0, 100_000)  # m, (0, 100 km]
    # simulation; the bounds keep one step and one episode finite in time: a step runs
    # simulation_frequency / policy_frequency <= MAX_SUBSTEPS physics sub-steps, an episode
    # time_limit * simulation_frequency <= MAX_EPISODE_SUBSTEPS of them
    policy_frequency: float = _number(10.0, 0, 1000)  # Hz, (0, 1000]; one env step
    simulation_frequency: float = _number(20.0, 0, 10_000)  # Hz, (0, 10 kHz]; physics sub-steps, a multiple of policy_frequency
    time_limit: float = _number(300.0, 0, 86_400)  # s, (0, one day]; the episode is truncated after this
    terminate_on_collision: bool = False
    terminate_on_departure: bool = False
    offroad_limit: float = _number(5.0, 0, 1000)  # m, (0, 1000]: beyond the road edge at which the episode ends (car is gone)
    collision_separation: float = _number(1.0, 0, 86_400)  # s, (0, one day]; renewed contact with the same car within this is one collision

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if "range" not in f.metadata and not isinstance(value, bool):  # the switches
                raise ConfigError(f"env.{f.name} must be true or false, got {value!r}")
        check_ranges(self, "env")
        if self.obstacle_spacing - self.obstacle_jitter < self.obstacle_length + self.ego_length:
            raise ConfigError(
                "env.obstacle_spacing minus env.obstacle_jitter must leave room for a car between "
                f"obstacles (>= obstacle_length + ego_length = {self.obstacle_length + self.ego_length} m), "
                f"got {self.obstacle_spacing} - {self.obstacle_jitter}"
            )
        gap = self.obstacle_spacing - self.obstacle_jitter  # the least distance between two obstacles
        obstacles = 1 + (self.road_length - self.end_clearance - self.first_obstacle_x) / gap
        if obstacles > MAX_OBSTACLES:
            raise ConfigError(
                f"env.road_length {self.road_length} holds up to {obstacles:.0f} obstacles at env.obstacle_spacing "
                f"{self.obstacle_spacing} - env.obstacle_jitter {self.obstacle_jitter}: at most {MAX_OBSTACLES} are allowed"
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
        if round(ratio) > MAX_SUBSTEPS:
            raise ConfigError(
                f"env.simulation_frequency / env.policy_frequency is {round(ratio)} physics sub-steps per step: "
                f"at most {MAX_SUBSTEPS} are allowed"
            )
        if self.time_limit * self.simulation_frequency > MAX_EPISODE_SUBSTEPS:
            raise ConfigError(
                f"env.time_limit {self.time_limit} s at env.simulation_frequency {self.simulation_frequency} Hz is "
                f"{self.time_limit * self.simulation_frequency:.0f} physics sub-steps per episode: "
                f"at most {MAX_EPISODE_SUBSTEPS} are allowed"
            )
        if self.ego_start_x >= self.road_length:
            raise ConfigError(f"env.ego_start_x {self.ego_start_x} is beyond env.road_length {self.road_length}")
        self._refuse_impassable()

    def _refuse_impassable(self) -> None:
        """Cars must leave a passable gap: two successive obstacles in the two lanes (at least spacing - jitter
        apart) make the ego move sideways by obstacle_width + ego_width - lane_width (when positive) in the
        stretch where it overlaps neither lengthwise, spacing - jitter - obstacle_length - ego_length; at the
        steering limit its centre turns on radius R = rear_axle / sin(beta_max), and an S of two arcs covers
        at most 2R (1 - sqrt(1 - (s / 2R)^2)) sideways in s metres (any distance once s >= 2R). A necessary
        condition: the body's turning is left out."""
        sideways = self.obstacle_width + self.ego_width - self.lane_width
        if sideways <= 0:
            return
        stretch = self.obstacle_spacing - self.obstacle_jitter - self.obstacle_length - self.ego_length
        radius = self.rear_axle / math.sin(math.atan(self.rear_axle * math.tan(self.max_steering) / self.wheelbase))
        reach = math.inf if stretch >= 2 * radius else 2 * radius * (1 - math.sqrt(1 - (stretch / (2 * radius)) ** 2))
        if sideways > reach:
            raise ConfigError(
                f"the obstacles leave no passable gap: between two cars in the two lanes the ego must move {sideways:g} m "
                f"sideways (env.obstacle_width + env.ego_width - env.lane_width) within {stretch:g} m (env.obstacle_spacing "
                f"- env.obstacle_jitter - env.obstacle_length - env.ego_length), and at env.max_steering "
                f"{self.max_steering} it covers at most {reach:.3g} m there")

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




def as_dict(config: Any) -> dict[str, Any]:
    return dataclasses.asdict(config)
