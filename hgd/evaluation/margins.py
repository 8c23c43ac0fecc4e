"""Equivalence margins δ on this bench's own scale, by one rule fixed before any result (MARGIN_RULE).

For each quantity a claim compares, the paper reports one or more pairs of groups (Table II: HG-DAgger
against DAgger and BC, DAgger against BC; Table I: outside against inside P̂). Each pair's *relative
difference* is ``|lower − higher| / higher``, ``higher`` the group the claim puts above the other (the
baseline in R1 and R4, outside P̂ in R2), so it lies in [0, 1] wherever the paper's own direction holds.
The quantity's relative margin is half the smallest of its pairs' relative differences
(``paper_relative_margins``, the defaults of eval.margins), and a comparison's δ is that share of
the mean over seeds, in this run, of the group the claim puts higher (``margin``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hgd.algorithms.methods import BC, DAGGER, HGDAGGER
from hgd.evaluation.stats import floats

__all__ = ["MARGIN_RULE", "PAPER_PAIRS", "margin", "paper_relative_margins"]

MARGIN_RULE = (
    "Equivalence margins δ, by one rule fixed before any result: for each quantity, half the smallest relative "
    "difference the paper reports between the groups a claim compares for it (|lower − higher| / higher, "
    "higher the group the claim puts above: Table II for HG-DAgger, DAgger and BC, Table I for outside vs inside "
    "P̂), applied to this run's mean over seeds of that higher group. A comparison is equivalent when its 90 % "
    "interval lies within ±δ (two one-sided tests at 5 %) and its 95 % interval does not decide it; with a higher "
    "group of mean 0 there is no margin. R3 (|log2 τ/optimum| against 1) and final (zero events) are bounds, not "
    "differences, and have no margin."
)

#: Per quantity (eval.margins.<key>, safety.<q> as safety_<q>): the paper's pairs (section, lower group,
#: higher group) in paper_results.json.
PAPER_PAIRS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "collision_rate": (("driving", HGDAGGER, DAGGER), ("driving", HGDAGGER, BC)),
    "departure_rate": (("driving", HGDAGGER, DAGGER), ("driving", HGDAGGER, BC)),
    "bhattacharyya": (("driving", HGDAGGER, DAGGER), ("driving", DAGGER, BC)),
    "safety.collision_rate": (("safety", "inside", "outside"),),
    "safety.departure_rate": (("safety", "inside", "outside"),),
    "safety.departure_duration_s": (("safety", "inside", "outside"),),
}


def paper_relative_margins(paper: Mapping[str, Any]) -> dict[str, float]:
    """{quantity: half the smallest relative difference of its PAPER_PAIRS} from paper_results.json's content."""
    out = {}
    for key, pairs in PAPER_PAIRS.items():
        metric = key.split(".", 1)[-1]
        rel = [abs(paper[sec][lo][metric] - paper[sec][hi][metric]) / paper[sec][hi][metric] for sec, lo, hi in pairs]
        out[key] = min(rel) / 2
    return out


def margin(relative: float, higher: Any) -> dict[str, Any]:
    """{"relative", "reference_mean", "delta"}: δ = relative × the mean of the finite per-seed values of the
    group the claim puts higher (``higher``); delta None when that mean is 0 or no seed counts."""
    x = floats("higher", higher)
    x = x[np.isfinite(x)]
    mean = float(x.mean()) if x.size else None
    delta = relative * mean if mean is not None and mean > 0 and math.isfinite(mean) else None
    return {"relative": float(relative), "reference_mean": mean, "delta": delta}
