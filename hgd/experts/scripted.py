"""pi_H: a full-state scripted driver that weaves between the obstacles."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hgd.errors import ConfigError
from hgd.validate import check_ranges, number
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout


@dataclass(frozen=True)
class ExpertConfig:
    # Every number has a range (hgd.validate), up to the world's bounds (speed 100 m/s, road 100 km)
    nominal_speed: float = number(4.5, 0, 100, low_open=True)  # m/s, (0, 100]; the paper's states sit around 4-5 m/s
    # s, (0, 3600]; pure-pursuit lookahead = max(lookahead_min, time * speed)
    lookahead_time: float = number(1.5, 0, 3600, low_open=True)
    lookahead_min: float = number(6.0, 0, 100_000, low_open=True)  # m, (0, 100 km]
    # m, (0, 100 km]; an obstacle farther ahead than this does not yet move us
    plan_distance: float = number(45.0, 0, 100_000, low_open=True)
    # m, [0, 100 km]; an obstacle counts as passed once our rear is this far past it
    clear_margin: float = number(1.0, 0, 100_000)
    max_steering: float = number(0.4, 0, math.pi / 2, low_open=True)  # rad, (0, pi/2]
    # 1/s, (0, 1000]; speed command = gain * (gap - standoff) when stuck behind
    brake_gain: float = number(0.8, 0, 1000, low_open=True)
    standoff: float = number(1.5, 0, 1000)  # m, [0, 1000]
    lateral_margin: float = number(0.3, 0, 20)  # m, [0, 20], of clearance wanted beside an obstacle

    def __post_init__(self) -> None:
        check_ranges(self, "expert.driver")


class ScriptedExpert:
    """Picks the lane that passes the next obstacle, reaches it by pure pursuit, tracks a speed.

    The target lane is the one not occupied by the first obstacle we have not yet
    passed (if it is within plan_distance); otherwise we keep the lane we are in.
    Steering is pure pursuit of the target lane's centre line. The speed command is
    nominal unless our body is still in the obstacle's lane and close to it, then we
    brake in proportion to the gap.
    """

    def __init__(self, world: WorldConfig, config: ExpertConfig | None = None) -> None:
        self.world = world
        self.config = config or ExpertConfig()
        if self.config.nominal_speed > world.max_speed:
            raise ConfigError(f"expert.driver.nominal_speed {self.config.nominal_speed} exceeds env.max_speed {world.max_speed}")

    def reference_obstacle(self, x: float, layout: Layout) -> int:
        """Index of the first obstacle not yet passed by clear_margin (len(layout) if none)."""
        return layout.first_uncleared(x - self.world.ego_length / 2 - self.config.clear_margin)

    def target_lane(self, x: float, y: float, layout: Layout, plan_distance: float | None = None) -> tuple[int, int]:
        """(target lane, index of the obstacle that decided it or len(layout))."""
        i = self.reference_obstacle(x, layout)
        plan = self.config.plan_distance if plan_distance is None else plan_distance
        if i < len(layout) and layout.xs[i] - x < plan:
            return 1 - layout.obstacles[i].lane, i
        return (0 if y >= 0.0 else 1), i

    def act(
        self, state: tuple[float, float, float, float], layout: Layout, plan_distance: float | None = None
    ) -> tuple[float, float]:
        """(steering, speed command); plan_distance overrides the config's for this decision."""
        w, c = self.world, self.config
        x, y, theta, speed = state
        lane, i = self.target_lane(x, y, layout, plan_distance)
        lookahead = max(c.lookahead_min, c.lookahead_time * speed)
        alpha = math.atan2(w.lane_center(lane) - y, lookahead) - theta
        steering = math.atan(2.0 * w.wheelbase * math.sin(alpha) / lookahead)
        steering = min(max(steering, -c.max_steering), c.max_steering)
        command = c.nominal_speed
        if i < len(layout):
            beside = (w.ego_width + w.obstacle_width) / 2 + c.lateral_margin
            if abs(y - layout.ys[i]) < beside:
                gap = layout.xs[i] - w.obstacle_length / 2 - (x + w.ego_length / 2)
                command = min(command, max(0.0, c.brake_gain * (gap - c.standoff)))
        return steering, command
