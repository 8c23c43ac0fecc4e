"""The four-word verdict of a paired comparison over seeds, and of a claim made of several.

A comparison judges the per-seed differences ``d_s = a_s - b_s`` of a claim "a < b" (side
"less") or "a > b" (side "greater"), strict or not (hgd.evaluation.stats.paired_verdict):

* **holds** / **fails**: the 95 % Student-t interval of d lies entirely on the claim's side /
  entirely on the other side (stats' rule, unchanged);
* **equivalent**: otherwise, when the 90 % Student-t interval of d lies strictly inside
  (-δ, +δ): two one-sided tests (TOST) at 5 % each reject "d ≤ -δ" and "d ≥ +δ". δ is the
  quantity's equivalence margin (EQUIVALENCE_RULE; the values are eval.equivalence_* in
  hgd.evaluation.config). A difference whose 95 % interval excludes 0 is never "equivalent",
  however small: holds / fails come first;
* **undecided**: neither, or fewer than 2 seeds. ``seeds_needed`` then says how many seeds
  would decide: the smallest N (≤ SEEDS_CAP) at which, at the observed mean difference m and
  sample standard deviation s, ``t_{0.975,N-1} s / sqrt(N) < |m|`` (the 95 % interval would
  exclude 0: holds or fails) or ``|m| + t_{0.95,N-1} s / sqrt(N) < δ`` (equivalent), whichever
  comes first. None with ``seeds_needed_more_than = SEEDS_CAP`` when no N up to the cap does;
  None alone (unknown) with fewer than 2 seeds (no spread to extrapolate). With s = 0 and n ≥ 2
  the interval is one point, which is always decided, so an undecided comparison has s > 0 and
  the search always ends: at m ≠ 0 by exclusion, at m = 0 by equivalence.

``p_improvement``: per seed, 1 when the difference lies on the claim's side (strictly lower for
"less": HG-DAgger better than the baseline when a is HG-DAgger), 1/2 on a tie, 0 otherwise;
``mean`` over the counted seeds and ``ci`` its 95 % percentile bootstrap interval
(scipy.stats.bootstrap, BOOTSTRAP_RESAMPLES resamples from a fixed seed, so the same input gives
the same bytes; None with fewer than 2 seeds).

A claim of several comparisons (``combine``): **fails** if any fails; else **holds** if all
hold; else **equivalent** if all are equivalent; else **undecided**, with ``seeds_needed`` the
largest of its undecided comparisons' (more than the cap if any is, unknown if any is unknown).
A claim whose comparisons are all decided but mix holds and equivalent is undecided with
``seeds_needed`` None: more seeds at the observed effects would not change them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from scipy import stats as sps

from hgd.errors import DataError
from hgd.evaluation.stats import CI_LEVEL, floats, paired_verdict

__all__ = ["EQUIVALENCE_LEVEL", "EQUIVALENCE_RULE", "SEEDS_CAP", "compare", "combine", "seeds_needed",
           "needed_fields", "needed_text", "p_improvement"]

#: Confidence level of the interval that must lie within ±δ (TOST at 5 % on each side).
EQUIVALENCE_LEVEL = 0.90
#: The largest number of seeds ``seeds_needed`` searches.
SEEDS_CAP = 10_000
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 20190520
_HOLDS = {"holds": True, "fails": False, "equivalent": None, "undecided": None}

EQUIVALENCE_RULE = (
    "Equivalence margins δ, one per quantity, by one rule fixed before any result: half the smallest "
    "difference the paper itself reports between the groups a claim compares for that quantity (Table II "
    "for HG-DAgger vs DAgger and vs BC, Table I for outside vs inside P̂); a comparison is equivalent when "
    "its 90 % interval lies within ±δ (two one-sided tests at 5 %) and its 95 % interval does not decide it. "
    "R3 (|log2 τ/optimum| against 1) and final (zero events) are bounds, not differences, and have no margin."
)


def _half_widths(sd: float, level: float, ns: np.ndarray) -> np.ndarray:
    return sps.t.ppf(0.5 + level / 2.0, ns - 1) * sd / np.sqrt(ns)


def seeds_needed(mean: float, sd: float, *, margin: float | None = None, null: float = 0.0,
                 cap: int = SEEDS_CAP) -> int | None:
    """The smallest N in [2, cap] at which ``mean ± t s/√N`` (95 %) excludes ``null``, or, with a
    ``margin``, ``mean ± t s/√N`` (90 %) lies strictly within ``null ± margin``; None if none does.

    ``mean`` and ``sd`` (the sample SD) are taken as they are observed; the interval is not clipped.
    """
    if not (math.isfinite(mean) and math.isfinite(sd)) or sd < 0:
        raise DataError(f"seeds_needed: mean {mean!r} and sd {sd!r} must be finite, sd >= 0")
    ns = np.arange(2, int(cap) + 1, dtype=np.float64)
    gap = abs(mean - null)
    ok = _half_widths(sd, CI_LEVEL, ns) < gap
    if margin is not None:
        ok |= gap + _half_widths(sd, EQUIVALENCE_LEVEL, ns) < margin
    hit = np.flatnonzero(ok)
    return int(ns[hit[0]]) if hit.size else None


def needed_fields(values: Any, *, margin: float | None = None, null: float = 0.0) -> dict[str, Any]:
    """``{"seeds_needed": N or None}`` (plus ``"seeds_needed_more_than": SEEDS_CAP`` when beyond the
    cap) for the finite per-seed ``values`` of an undecided test; N None when fewer than 2 count."""
    x = floats("values", values)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return {"seeds_needed": None}
    n = seeds_needed(float(x.mean()), float(x.std(ddof=1)), margin=margin, null=null)
    return {"seeds_needed": n} if n is not None else {"seeds_needed": None, "seeds_needed_more_than": SEEDS_CAP}


def needed_text(entry: Mapping[str, Any]) -> str:
    """"N seeds", "more than 10,000 seeds" or "an unknown number of seeds" for an undecided entry."""
    if entry.get("seeds_needed") is not None:
        return f"{entry['seeds_needed']:,} seeds"
    if entry.get("seeds_needed_more_than") is not None:
        return f"more than {entry['seeds_needed_more_than']:,} seeds"
    return "an unknown number of seeds"


def p_improvement(diff: Any, side: str) -> dict[str, Any]:
    """``{"mean", "ci", "n"}``: the share of seeds whose difference lies on ``side`` (ties 1/2); see the module doc."""
    d = floats("diff", diff)
    d = d[np.isfinite(d)]
    wins = np.where(d == 0, 0.5, (d < 0) if side == "less" else (d > 0)).astype(np.float64)
    if wins.size == 0:
        return {"mean": None, "ci": None, "n": 0}
    ci = None
    if wins.size >= 2:
        if np.all(wins == wins[0]):  # every resample is the same: the interval is that point
            ci = [float(wins[0]), float(wins[0])]
        else:
            res = sps.bootstrap((wins,), np.mean, n_resamples=BOOTSTRAP_RESAMPLES, method="percentile",
                                confidence_level=CI_LEVEL, vectorized=True, rng=np.random.default_rng(BOOTSTRAP_SEED))
            ci = [float(res.confidence_interval.low), float(res.confidence_interval.high)]
    return {"mean": float(wins.mean()), "ci": ci, "n": int(wins.size)}


def compare(a: Any, b: Any, side: str, *, strict: bool = True, margin: float | None = None) -> dict[str, Any]:
    """The four-word verdict on "a < b" (``side`` "less") or "a > b" ("greater") over paired seeds.

    Returns paired_verdict's ``{"holds", "diff", "side", "strict"}`` (holds None when equivalent or
    undecided) plus ``"verdict"`` (VERDICTS), ``"ci90"`` (the 90 % interval of the difference or
    None), ``"margin"`` (δ, or None: no equivalence verdict), ``"p_improvement"`` and, when
    undecided, ``seeds_needed`` (module doc).
    """
    if margin is not None and not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin > 0):
        raise DataError(f"margin: expected a positive finite number or None, got {margin!r}")
    out = paired_verdict(a, b, side, strict=strict)
    d = floats("a - b", out["diff"]["per_seed"])
    d = d[np.isfinite(d)]
    ci90 = None
    if d.size >= 2:
        half = float(_half_widths(float(d.std(ddof=1)), EQUIVALENCE_LEVEL, np.array([d.size]))[0])
        ci90 = [float(d.mean()) - half, float(d.mean()) + half]
    if out["holds"] is not None:
        verdict = "holds" if out["holds"] else "fails"
    elif ci90 is not None and margin is not None and -margin < ci90[0] and ci90[1] < margin:
        verdict = "equivalent"
    else:
        verdict = "undecided"
    out.update(verdict=verdict, ci90=ci90, margin=margin, p_improvement=p_improvement(d if d.size else [None], side))
    if verdict == "undecided":
        out.update(needed_fields(d if d.size else [None], margin=margin))
    return out


def combine(tests: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """A claim's ``{"verdict", "holds"}`` (and ``seeds_needed`` when undecided) from its comparisons' (module doc)."""
    tests = list(tests)
    words = [t["verdict"] for t in tests]
    if "fails" in words:
        verdict = "fails"
    else:
        verdict = next((w for w in ("holds", "equivalent") if words and all(x == w for x in words)), "undecided")
    out: dict[str, Any] = {"verdict": verdict, "holds": _HOLDS[verdict]}
    if verdict == "undecided":
        open_ = [t for t in tests if t["verdict"] == "undecided"]
        if any(t.get("seeds_needed_more_than") is not None for t in open_):
            out.update(seeds_needed=None, seeds_needed_more_than=SEEDS_CAP)
        elif not open_ or any(t.get("seeds_needed") is None for t in open_):
            out["seeds_needed"] = None
        else:
            out["seeds_needed"] = max(t["seeds_needed"] for t in open_)
    return out
