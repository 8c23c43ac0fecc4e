"""The human gate g(x) = 1[x not in P] with hysteresis.

P, the expert's permitted set, is judged on the full state:
- road edge: the body stays `edge_margin` clear of the edge now and over the next
  `edge_horizon` seconds of straight-line travel;
- heading: |theta| <= max_heading;
- obstacles: along the straight-line path of the next `ttc` seconds, the body must
  pass every obstacle beside it with `lateral_margin` to spare.
Once the expert has taken control it keeps it until a stricter return condition holds
(the same tests with the `return_*` values, and the car near a lane centre and
aligned with the road) for at least `min_hold` seconds of control in total; then it
hands back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hgd.errors import ConfigError
from hgd.validate import check_ranges, number
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout


@dataclass(frozen=True)
class GateConfig:
    # Every number has a range (hgd.validate): lengths up to env.lane_width's bound 20 m, angles up to
    # pi, look-aheads up to an hour (each step scans the obstacles within ttc x speed ahead)
    edge_margin: float = number(0.2, 0, 20)  # m, [0, 20], between the body and the road edge
    edge_horizon: float = number(1.0, 0, 3600)  # s, [0, 3600]
    # rad (23 deg), [0, pi]: P must hold the expert's own lane changes (the human preset reaches |theta| 0.364 rad
    # on 100 roads; 0.35 put 0.44 % of its own steps outside P); the tightest 0.05 step that does
    max_heading: float = number(0.40, 0, math.pi)
    ttc: float = number(2.5, 0, 3600)  # s, [0, 3600]
    lateral_margin: float = number(0.2, 0, 20)  # m, [0, 20]
    # hand-back: stricter
    return_ttc: float = number(4.0, 0, 3600)  # s, [0, 3600], and >= ttc
    return_edge_margin: float = number(0.5, 0, 20)  # m, [0, 20]
    return_heading: float = number(0.1, 0, math.pi)  # rad, [0, pi], and <= max_heading
    return_lane_offset: float = number(0.4, 0, 20)  # m from a lane centre, [0, 20]
    min_hold: float = number(1.0, 0, 86_400)  # s, [0, one day]

    def __post_init__(self) -> None:
        check_ranges(self, "expert.gate")
        if self.return_ttc < self.ttc:
            raise ConfigError(f"gate.return_ttc ({self.return_ttc}) must be >= gate.ttc ({self.ttc}): hand-back is stricter")
        if self.return_heading > self.max_heading:
            raise ConfigError("gate.return_heading must be <= gate.max_heading: hand-back is stricter")


class PermittedSet:
    """Membership tests of the expert's permitted set P (full state)."""

    def __init__(self, world: WorldConfig, config: GateConfig) -> None:
        self.world = world
        self.config = config

    def is_safe(
        self, state: tuple[float, float, float, float], layout: Layout, *, strict: bool = False
    ) -> bool:
        w, c = self.world, self.config
        x, y, theta, speed = state
        max_heading = c.return_heading if strict else c.max_heading
        if abs(theta) > max_heading:
            return False
        edge = w.half_width - w.ego_width / 2 - (c.return_edge_margin if strict else c.edge_margin)
        drift = speed * math.sin(theta) * c.edge_horizon
        if abs(y) > edge or abs(y + drift) > edge:
            return False
        if strict and min(abs(y - w.lane_center(0)), abs(y - w.lane_center(1))) > c.return_lane_offset:
            return False
        # Straight-line prediction: over the stretch where an obstacle is beside us
        # (from reaching its rear until our rear clears its front), does our swept
        # lateral interval come within lateral_margin of it, within the ttc horizon?
        horizon = (c.return_ttc if strict else c.ttc) * max(speed, 0.1)
        slope = math.tan(theta)
        half_extent = (w.ego_width * math.cos(theta) + w.ego_length * abs(math.sin(theta))) / 2
        beside = half_extent + w.obstacle_width / 2 + c.lateral_margin
        front = x + w.ego_length / 2
        i = layout.first_uncleared(x - w.ego_length / 2)
        n = len(layout)
        while i < n:
            gap = layout.xs[i] - w.obstacle_length / 2 - front
            if gap > horizon:
                break
            near, far = max(gap, 0.0), min(gap + w.obstacle_length + w.ego_length, horizon)
            y_near, y_far = y + near * slope, y + far * slope
            y_o = layout.ys[i]
            if max(y_near, y_far) > y_o - beside and min(y_near, y_far) < y_o + beside:
                return False
            i += 1
        return True


class HumanGate:
    """Stateful gate: update() every step returns (expert in control, taking control now)."""

    def __init__(self, world: WorldConfig, config: GateConfig | None = None) -> None:
        self.config = config or GateConfig()
        self.permitted = PermittedSet(world, self.config)
        self.dt = world.dt
        self.reset()

    def reset(self) -> None:
        self.in_control = False
        self.held = 0.0

    def update(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[bool, bool]:
        if not self.in_control:
            if self.permitted.is_safe(state, layout):
                return False, False
            self.in_control, self.held = True, 0.0
            return True, True
        self.held += self.dt
        # tolerance: ten steps of dt = 0.1 sum to 0.9999999999999999 s, which must count as 1 s
        if self.held >= self.config.min_hold - 1e-9 and self.permitted.is_safe(state, layout, strict=True):
            self.in_control = False
            return False, False
        return True, False
