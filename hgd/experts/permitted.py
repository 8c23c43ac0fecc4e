"""The permitted set P fitted to the expert's own driving in its world (issue 23).

P's limits were the paper world's person's (hgd.experts.gate.UNFITTED); in a world with wider lanes the
expert's own lane changes reach steeper headings, in a denser one it passes obstacles closer and later,
and a fixed P then clipped its own driving (1.6 % and 5.7 % of its steps outside P): the simulated
person took over from driving of their own kind. The rule, written down before any result:

1. heading: max_heading = the expert's largest |theta| on D_BC plus HEADING_MARGIN (0.02 rad), rounded
   up to a multiple of HEADING_STEP (0.05 rad), and at least return_heading (the paper's world gives
   0.358 + 0.02 -> 0.40 rad, the earlier fixed value);
2. while more than FIT_SHARE (0.05 %) of the expert's D_BC steps lie outside P, the test the most of them
   fail is loosened by the smallest change of one of its limits, on its grid, that brings any of those
   steps back inside: the edge test's edge_margin in steps of 0.05 m (down to 0); the obstacle test's
   lateral_margin in steps of 0.05 m (down to 0) or ttc in steps of 0.25 s (down to 0.25 s), the fewer
   steps, lateral_margin on a tie. The fit stops where no such change is left. The loosened limits start
   at UNFITTED.
   The budget is not 0 because the straight-line prediction judges a few of the expert's curving passes
   as conflicts at any look-ahead.

A limit the user set (a number in GateConfig) is neither fitted nor loosened. `check_outside` refuses a
P that leaves more than MAX_OUTSIDE (0.1 %) of the expert's steps outside, naming the limits at fault.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hgd.errors import ConfigError, DataError
from hgd.experts.gate import UNFITTED, GateConfig, PermittedSet
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

HEADING_MARGIN = 0.02  # rad added to the expert's heading envelope
HEADING_STEP = 0.05  # rad: max_heading is a multiple of it
FIT_SHARE = 5e-4  # the fit loosens P until at most this share of the expert's steps lie outside
MAX_OUTSIDE = 1e-3  # a P leaving more of them outside is refused
# test -> the limits that loosen it, in order: (key, step, floor)
LOOSEN: dict[str, tuple[tuple[str, float, float], ...]] = {
    "edge": (("edge_margin", 0.05, 0.0),),
    "obstacles": (("lateral_margin", 0.05, 0.0), ("ttc", 0.25, 0.25)),  # the fewer steps; lateral_margin on a tie
}
RULE = ("P fitted to the expert's own driving on each seed's D_BC (hgd.experts.permitted): max_heading = its "
        f"largest |theta| + {HEADING_MARGIN} rad rounded up to a multiple of {HEADING_STEP} rad; while more than "
        f"{FIT_SHARE:.2%} of its steps lie outside P, the test most of them fail is loosened (edge_margin in "
        "steps of 0.05 m; lateral_margin 0.05 m or ttc 0.25 s steps) by the fewest steps that bring any back; a limit set in the config is used as given, and "
        f"more than {MAX_OUTSIDE:.1%} of the expert's steps outside P is refused")


@dataclass(frozen=True)
class PermittedFit:
    """A fitted P: its gate settings (every limit a number), the limits the rule set, the expert's heading
    envelope, and how many of the expert's steps lie outside it."""

    gate: GateConfig
    fitted: tuple[str, ...]
    max_abs_heading: float
    steps: int
    outside: int

    @property
    def outside_share(self) -> float:
        return self.outside / self.steps

    def to_dict(self) -> dict:
        return {"gate": dataclasses.asdict(self.gate), "fitted": list(self.fitted),
                "max_abs_heading": self.max_abs_heading, "steps": self.steps, "outside": self.outside,
                "expert_outside_p": self.outside_share}


def envelope_heading(max_abs_heading: float, return_heading: float) -> float:
    """Rule 1: max_heading from the expert's largest |theta|."""
    steps = math.ceil(round((max_abs_heading + HEADING_MARGIN) / HEADING_STEP, 9))
    return max(round(steps * HEADING_STEP, 10), return_heading)


def fit_permitted(world: WorldConfig, config: GateConfig, states: np.ndarray, layouts: Sequence[Layout]
                  ) -> PermittedFit:
    """P fitted (the module's rule) to the expert's steps: states (T, 4) of (x, y, theta, speed), state t on
    layouts[t] (D_BC's state column, each row on the road of its seed: hgd.protocol.fit_gate)."""
    states = np.asarray(states, dtype=np.float64).reshape(-1, 4)
    if len(states) == 0 or len(layouts) != len(states):
        raise DataError(f"fit_permitted needs the expert's steps and a layout for each, got {len(states)} "
                        f"states and {len(layouts)} layouts")
    fitted = config.unset()
    envelope = float(np.abs(states[:, 2]).max())
    values = {k: UNFITTED[k] for k in fitted}
    if "max_heading" in fitted:
        values["max_heading"] = envelope_heading(envelope, config.return_heading)
    gate = dataclasses.replace(config, **values)
    rows = [tuple(s) for s in states.tolist()]
    failing = _failing(world, gate, rows, layouts, range(len(rows)))
    while len(failing) > FIT_SHARE * len(rows):
        counts = {t: sum(t in f for f in failing.values()) for t in PermittedSet.TESTS}
        test = max(PermittedSet.TESTS, key=lambda t: counts[t])  # the first of the most failed
        options = [_smallest_gain(world, gate, key, delta, floor, rows, layouts, failing)
                   for key, delta, floor in LOOSEN.get(test, ()) if key in fitted]
        options = [o for o in options if o is not None]
        if not options:
            break
        _, gate, failing = min(options, key=lambda option: option[0])  # the fewest steps, the first on a tie
    return PermittedFit(gate, fitted, envelope, len(rows), len(failing))


def _smallest_gain(world: WorldConfig, gate: GateConfig, key: str, delta: float, floor: float, rows: list,
                   layouts: Sequence[Layout], failing: dict) -> tuple[int, GateConfig, dict] | None:
    """(steps, the gate, its failing rows) after the fewest steps of `key` down its grid that bring any of the
    failing rows inside; None if none does before the floor."""
    steps, value = 0, getattr(gate, key)
    while value > floor + 1e-12:
        steps, value = steps + 1, max(floor, round(value - delta, 10))
        looser = dataclasses.replace(gate, **{key: value})
        still = _failing(world, looser, rows, layouts, failing)
        if len(still) < len(failing):
            return steps, looser, still
    return None


def _failing(world: WorldConfig, gate: GateConfig, rows: list, layouts: Sequence[Layout], which
             ) -> dict[int, tuple[str, ...]]:
    """{row: the tests it fails} for the rows of `which` outside P."""
    permitted = PermittedSet(world, gate)
    failed = {i: permitted.failed(rows[i], layouts[i]) for i in which}
    return {i: f for i, f in failed.items() if f}


def check_outside(fit: PermittedFit, where: str = "") -> None:
    """ConfigError when more than MAX_OUTSIDE of the expert's steps lie outside the fitted P, naming the
    limits the user set (not fitted) or those the fit could loosen no further."""
    if fit.outside_share <= MAX_OUTSIDE:
        return
    given = [k for k in UNFITTED if k not in fit.fitted]
    floors = [k for steps in LOOSEN.values() for k, _, lo in steps if k in fit.fitted and getattr(fit.gate, k) <= lo + 1e-12]
    keys = ", ".join(f"expert.gate.{k}={getattr(fit.gate, k):g}" for k in [*given, *floors]) or "no limit"
    raise ConfigError(
        f"{where}the permitted set P leaves {fit.outside} of the expert's {fit.steps} D_BC steps ({fit.outside_share:.2%}) "
        f"outside, more than {MAX_OUTSIDE:.1%}: the simulated person would take over from driving of their own "
        f"kind; at fault: {keys} (set in the config, or loosened as far as the rule goes: "
        "leave the limits unset, null, to fit them)")
