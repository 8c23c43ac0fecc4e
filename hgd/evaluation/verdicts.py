"""The verdict of a paired comparison over seeds, and of a claim made of several (the rule, once).

A comparison judges the per-seed differences ``d_s = a_s - b_s`` of a claim "a < b" (side "less")
or "a > b" (side "greater"), strict ("<", ">") or not ("≤", "≥"); ``verdict`` is what was measured:

* **holds** / **fails**: the 95 % Student-t interval of d lies entirely on the claim's side /
  entirely on the other side (hgd.evaluation.stats.paired_verdict);
* **equivalent**: otherwise, when the 90 % Student-t interval of d lies strictly inside (-δ, +δ):
  two one-sided tests (TOST) at 5 % each. δ is the comparison's margin (MARGIN_RULE). A difference
  whose 95 % interval excludes 0 is never "equivalent", however small: holds / fails come first;
* **undecided**: neither, or fewer than 2 seeds.

What the verdict means for the claim (``outcome``, CLAIM_RULE): holds and fails as they are; an
*equivalent* part satisfies a non-strict claim ("at or below": "at" holds) and fails a strict one
(the claimed difference is absent at ±δ); a part that is **not measurable** (``measurable: false``:
in more than NOT_MEASURABLE_SHARE of the seeds neither group had an event, or the quantity is
undefined, e.g. a departure duration with no departure) is left out of the claim. A claim fails if
any measurable part fails, holds if every measurable part holds, else is undecided; a claim with
no measurable part is undecided, "not measurable here". An undecided claim's ``seeds_needed`` is the
fewest of its undecided parts likely to fail (it fails at the first), else the most of those likely to
hold (it holds once the last does).

``seeds_needed`` (an undecided part or claim): the smallest N (≤ SEEDS_CAP) at which a test at the
observed mean difference m and sample SD s would decide with POWER (80 %) — the 95 % interval
excluding 0 (power of the two-sided one-sample t-test, noncentral t) or, with a margin, the 90 %
interval within ±δ (TOST's power) — with ``decision_likely`` the word that decision would take.
None with ``seeds_needed_more_than = SEEDS_CAP`` when no N up to the cap reaches the power; None
alone with fewer than 2 seeds (no spread to extrapolate).

``p_improvement``: per seed, 1 when the difference lies on the claim's side, 1/2 on a tie, 0
otherwise; ``mean`` over the counted seeds and ``ci`` its 95 % percentile bootstrap interval
(scipy.stats.bootstrap from a fixed seed; None with fewer than 2 seeds).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from scipy import stats as sps

from hgd.errors import DataError
from hgd.evaluation.stats import CI_LEVEL, floats, paired_verdict

__all__ = ["CLAIM_RULE", "EQUIVALENCE_LEVEL", "NOT_MEASURABLE_SHARE", "POWER", "SEEDS_CAP", "combine", "compare",
           "measurable", "needed_fields", "needed_text", "outcome", "p_improvement", "seeds_needed"]

#: Confidence level of the interval that must lie within ±δ (TOST at 5 % on each side).
EQUIVALENCE_LEVEL = 0.90
#: The power at which ``seeds_needed`` counts a test as deciding.
POWER = 0.80
#: The largest number of seeds ``seeds_needed`` searches.
SEEDS_CAP = 10_000
#: A part is not measurable when more than this share of its seeds had no event in either group.
NOT_MEASURABLE_SHARE = 0.5
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 20190520
_HOLDS = {"holds": True, "fails": False, "undecided": None}

CLAIM_RULE = (
    "A claim's parts are combined by the claim's own logic: for a non-strict part (≤, ≥) an equivalent "
    "difference satisfies it; for a strict part (<, >) an equivalent difference means the claimed difference is "
    "absent, and the part fails at ±δ. A part whose measure cannot discriminate here (in more than half of the "
    "seeds neither group had an event, or the quantity is undefined) is not measurable: it is named and left out. "
    "A claim fails if any measurable part fails, holds if every measurable part holds, and is otherwise undecided "
    "(a claim with no measurable part: undecided, not measurable here). Seeds needed: the seeds at which the test "
    "would decide with 80 % power at the observed mean difference and spread."
)


def _half_widths(sd: float, level: float, ns: np.ndarray) -> np.ndarray:
    return sps.t.ppf(0.5 + level / 2.0, ns - 1) * sd / np.sqrt(ns)


def _powers(mean: float, sd: float, ns: np.ndarray, margin: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Per N: the power of the two-sided 95 % t-test of ``mean`` against 0, and TOST's against ±``margin``."""
    df = ns - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.sqrt(ns) / sd
        tc = sps.t.ppf(0.5 + CI_LEVEL / 2.0, df)
        nc = mean * scale
        exclude = sps.nct.sf(tc, df, nc) + sps.nct.cdf(-tc, df, nc)
        if margin is None:
            return exclude, np.zeros_like(ns)
        te = sps.t.ppf(0.5 + EQUIVALENCE_LEVEL / 2.0, df)
        equivalent = np.maximum(sps.nct.cdf(-te, df, (mean - margin) * scale) - sps.nct.cdf(te, df, (mean + margin) * scale), 0.0)
    return exclude, equivalent


def seeds_needed(mean: float, sd: float, *, margin: float | None = None, cap: int = SEEDS_CAP
                 ) -> tuple[int | None, str | None]:
    """(N, which) — the smallest N in [2, cap] at which the 95 % t-test against 0 (``which`` "exclude")
    or, with a ``margin``, TOST within ±margin ("equivalent") reaches POWER at the observed ``mean``
    and sample SD ``sd``; (None, None) if none does. With sd = 0 the test at n ≥ 2 is decided already."""
    if not (math.isfinite(mean) and math.isfinite(sd)) or sd < 0:
        raise DataError(f"seeds_needed: mean {mean!r} and sd {sd!r} must be finite, sd >= 0")
    if sd == 0:
        return (2, "exclude") if mean != 0 or margin is None else (2, "equivalent")
    ns = np.arange(2, int(cap) + 1, dtype=np.float64)
    exclude, equivalent = _powers(mean, sd, ns, margin)
    ok_ex, ok_eq = np.flatnonzero(exclude >= POWER), np.flatnonzero(equivalent >= POWER)
    first_ex = int(ok_ex[0]) if ok_ex.size else None
    first_eq = int(ok_eq[0]) if ok_eq.size else None
    if first_ex is None and first_eq is None:
        return None, None
    if first_eq is None or (first_ex is not None and first_ex <= first_eq):
        return int(ns[first_ex]), "exclude"
    return int(ns[first_eq]), "equivalent"


def needed_fields(values: Any, *, margin: float | None = None, side: str = "less", strict: bool = True,
                  null: float = 0.0) -> dict[str, Any]:
    """``{"seeds_needed": N or None, "decision_likely": word}`` (plus ``"seeds_needed_more_than": SEEDS_CAP``
    when beyond the cap) for the finite per-seed ``values`` of an undecided test of "values − null < 0"
    (``side`` "less") or "> 0"; N None when fewer than 2 count. ``decision_likely`` is the claim-logic
    outcome the deciding test would most likely give (outcome())."""
    x = floats("values", values)
    x = x[np.isfinite(x)] - null
    if x.size < 2:
        return {"seeds_needed": None}
    m = float(x.mean())
    n, which = seeds_needed(m, float(x.std(ddof=1)), margin=margin)
    if n is None:
        return {"seeds_needed": None, "seeds_needed_more_than": SEEDS_CAP}
    if which == "equivalent":
        word = "equivalent"
    else:
        word = "holds" if (m < 0) == (side == "less") else "fails"
    return {"seeds_needed": n, "decision_likely": outcome(word, strict)}


def needed_text(entry: Mapping[str, Any]) -> str:
    """"N seeds (80 % power; most likely <word>)", "more than 10,000 seeds" or, with fewer than 2 seeds
    counted (no spread to extrapolate from), "more seeds than the two needed for a spread"."""
    if entry.get("seeds_needed") is not None:
        likely = entry.get("decision_likely")
        return f"{entry['seeds_needed']:,} seeds" + (f" (80 % power; most likely {likely})" if likely else "")
    if entry.get("seeds_needed_more_than") is not None:
        return f"more than {entry['seeds_needed_more_than']:,} seeds"
    return "more seeds than the two needed for a spread"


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


def measurable(a: Any, b: Any, *, events: bool = True) -> dict[str, Any]:
    """``{"measurable", "no_event_share"}``: the share of seeds where the quantity is undefined in either
    group (None / NaN) or, for counts of ``events``, neither group has one (both 0); measurable unless that
    share exceeds NOT_MEASURABLE_SHARE."""
    xa, xb = floats("a", a), floats("b", b)
    silent = ~(np.isfinite(xa) & np.isfinite(xb))
    if events:
        silent |= (xa == 0) & (xb == 0)
    share = float(silent.mean())
    return {"measurable": share <= NOT_MEASURABLE_SHARE, "no_event_share": share}


def outcome(verdict: str, strict: bool) -> str:
    """What a part's measured ``verdict`` means for its claim: holds / fails / undecided (module doc)."""
    if verdict == "equivalent":
        return "fails" if strict else "holds"
    return verdict


def compare(a: Any, b: Any, side: str, *, strict: bool = True, margin: float | None = None,
            events: bool = False) -> dict[str, Any]:
    """The verdict on "a < b" (``side`` "less") or "a > b" ("greater") over paired seeds.

    Returns paired_verdict's ``{"holds", "diff", "side", "strict"}`` plus ``"verdict"`` (the measured
    word), ``"outcome"`` (what it means for the claim), ``"ci90"``, ``"margin"`` (δ or None),
    ``"p_improvement"``, ``"measurable"`` and ``"no_event_share"`` (``events``: a and b count events, so
    a seed where both are 0 says nothing; otherwise only an undefined value does) and, when the outcome
    is undecided and the part measurable, ``seeds_needed`` and ``decision_likely`` (module doc).
    ``holds`` is the outcome as True / False / None.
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
    measure = measurable(a, b, events=events)
    result = "undecided" if not measure["measurable"] else outcome(verdict, strict)
    out.update(verdict=verdict, outcome=result, holds=_HOLDS[result], ci90=ci90, margin=margin, **measure,
               p_improvement=p_improvement(d if d.size else [None], side))
    if result == "undecided" and measure["measurable"]:
        out.update(needed_fields(d if d.size else [None], margin=margin, side=side, strict=strict))
    return out


def combine(tests: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """A claim's ``{"verdict", "holds", "measurable"}`` (and ``seeds_needed`` when undecided) from its parts'
    outcomes, the parts that are not measurable left out (module doc)."""
    parts = [t for t in tests if t.get("measurable", True)]
    words = [t.get("outcome", t["verdict"]) for t in parts]
    if not parts:
        return {"verdict": "undecided", "holds": None, "measurable": False, "seeds_needed": None}
    verdict = "fails" if "fails" in words else ("holds" if all(w == "holds" for w in words) else "undecided")
    out: dict[str, Any] = {"verdict": verdict, "holds": _HOLDS[verdict], "measurable": True}
    if verdict == "undecided":
        open_ = [t for t, w in zip(parts, words) if w == "undecided"]
        if any(t.get("seeds_needed_more_than") is not None for t in open_):
            out.update(seeds_needed=None, seeds_needed_more_than=SEEDS_CAP)
        elif any(t.get("seeds_needed") is None for t in open_):
            out["seeds_needed"] = None
        else:
            # the claim is decided by its first part to fail, else once its last part holds: the fewest
            # seeds of the parts likely to fail, else the most of those likely to hold
            failing = [t for t in open_ if t.get("decision_likely") == "fails"]
            pick = min(failing, key=lambda t: t["seeds_needed"]) if failing else max(open_, key=lambda t: t["seeds_needed"])
            out.update(seeds_needed=pick["seeds_needed"], decision_likely=pick.get("decision_likely"))
    return out
