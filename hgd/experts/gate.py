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

P fitted to the expert (issue 23): max_heading, edge_margin, lateral_margin and ttc default to None,
fitted to the expert's own driving in each world by hgd.experts.permitted.fit_permitted (the pipeline's
`permitted` stage, on each seed's D_BC); a number given for one of them is used as it is. A gate built
from a config with some of them unfitted uses UNFITTED for those: the paper world's person, where the
fit starts from.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from hgd.errors import ConfigError
from hgd.validate import check_ranges, number
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

#: The limits fitted to the expert where unset (None), and their values in the paper's world where no fit
#: was made: max_heading is what the heading rule (hgd.experts.permitted) gives there (the human preset
#: reaches |theta| 0.364 rad on 100 roads: 0.40), the others are the paper world's person's judgement,
#: the strictest values the fit loosens from.
UNFITTED: dict[str, float] = {"max_heading": 0.40, "edge_margin": 0.2, "lateral_margin": 0.2, "ttc": 2.5}


@dataclass(frozen=True)
class GateConfig:
    # Every number has a range (hgd.validate): lengths up to env.lane_width's bound 20 m, angles up to
    # pi, look-aheads up to an hour (each step scans the obstacles within ttc x speed ahead). None:
    # fitted to the expert (module docstring; UNFITTED where no fit was made)
    edge_margin: float | None = number(None, 0, 20)  # m, [0, 20], between the body and the road edge
    edge_horizon: float = number(1.0, 0, 3600)  # s, [0, 3600]
    max_heading: float | None = number(None, 0, math.pi)  # rad, [0, pi]
    ttc: float | None = number(None, 0, 3600)  # s, [0, 3600]
    lateral_margin: float | None = number(None, 0, 20)  # m, [0, 20]
    # hand-back: stricter
    return_ttc: float = number(4.0, 0, 3600)  # s, [0, 3600], and >= ttc
    return_edge_margin: float = number(0.5, 0, 20)  # m, [0, 20]
    return_heading: float = number(0.1, 0, math.pi)  # rad, [0, pi], and <= max_heading
    return_lane_offset: float = number(0.4, 0, 20)  # m from a lane centre, [0, 20]
    min_hold: float = number(1.0, 0, 86_400)  # s, [0, one day]

    def __post_init__(self) -> None:
        check_ranges(self, "expert.gate")
        # an unset limit is checked at UNFITTED, where the fit starts (it loosens ttc only down to return_ttc
        # and fits max_heading at least return_heading)
        ttc = UNFITTED["ttc"] if self.ttc is None else self.ttc
        if self.return_ttc < ttc:
            raise ConfigError(f"gate.return_ttc ({self.return_ttc}) must be >= gate.ttc ({ttc}): hand-back is stricter")
        if self.return_heading > (UNFITTED["max_heading"] if self.max_heading is None else self.max_heading):
            raise ConfigError("gate.return_heading must be <= gate.max_heading: hand-back is stricter")

    def unset(self) -> tuple[str, ...]:
        """The limits left to the fit (None), in UNFITTED's order."""
        return tuple(k for k in UNFITTED if getattr(self, k) is None)

    def resolved(self) -> GateConfig:
        """Every limit a number: the unset ones at UNFITTED."""
        return dataclasses.replace(self, **{k: UNFITTED[k] for k in self.unset()})


class PermittedSet:
    """Membership tests of the expert's permitted set P (full state); `config`'s unset limits at UNFITTED."""

    TESTS = ("heading", "edge", "obstacles")

    def __init__(self, world: WorldConfig, config: GateConfig) -> None:
        self.world = world
        self.config = config.resolved()

    def is_safe(
        self, state: tuple[float, float, float, float], layout: Layout, *, strict: bool = False
    ) -> bool:
        w, c = self.world, self.config
        if not self.heading_ok(state, strict):
            return False
        if not self.edge_ok(state, strict):
            return False
        if strict and min(abs(state[1] - w.lane_center(0)), abs(state[1] - w.lane_center(1))) > c.return_lane_offset:
            return False
        return self.obstacles_ok(state, layout, strict)

    def failed(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[str, ...]:
        """The tests of TESTS that `state` fails (none: it lies in P)."""
        oks = (self.heading_ok(state), self.edge_ok(state), self.obstacles_ok(state, layout))
        return tuple(name for name, ok in zip(self.TESTS, oks) if not ok)

    def heading_ok(self, state: tuple[float, float, float, float], strict: bool = False) -> bool:
        c = self.config
        return abs(state[2]) <= (c.return_heading if strict else c.max_heading)

    def edge_ok(self, state: tuple[float, float, float, float], strict: bool = False) -> bool:
        w, c = self.world, self.config
        _, y, theta, speed = state
        edge = w.half_width - w.ego_width / 2 - (c.return_edge_margin if strict else c.edge_margin)
        drift = speed * math.sin(theta) * c.edge_horizon
        return abs(y) <= edge and abs(y + drift) <= edge

    def obstacles_ok(self, state: tuple[float, float, float, float], layout: Layout, strict: bool = False) -> bool:
        """Straight-line prediction: over the stretch where an obstacle is beside us (from reaching its
        rear until our rear clears its front), does our swept lateral interval come within
        lateral_margin of it, within the ttc horizon?"""
        w, c = self.world, self.config
        x, y, theta, speed = state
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
        self.config = (config or GateConfig()).resolved()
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
