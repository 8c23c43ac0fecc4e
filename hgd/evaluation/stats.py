"""Intervals over training seeds and paired verdicts, for the claim checks (hgd.evaluation.claims).

Interval: the two-sided 95 % Student-t confidence interval for the mean over training seeds,
``mean ± t_{0.975, n-1} · s / sqrt(n)`` (``s`` the sample standard deviation, ddof = 1). Each
seed reruns the whole pipeline (expert data, training, evaluation), so the per-seed values are
independent draws; with the few seeds of the protocol (5) the t quantile, not the normal one,
is the honest width (t_{0.975, 4} = 2.776). A non-negative quantity (a rate, a distance, a count)
has its interval clipped at 0. Values that are None, NaN or ±inf stay in ``per_seed`` (NaN and
None as None, so the list aligns with the seeds) but are left out of the mean and interval;
``n`` says how many counted. With fewer than 2 counted values the interval is None ("n/a").

Paired verdict on a claim ``a < b`` (or ``a > b``): the differences ``a_s - b_s`` of the same seed
s (same seed ⇒ same layouts and starts) get the interval above (not clipped). The claim holds
when the interval lies entirely on the claim's side, fails when it lies entirely on the other
side, and is undecided (None) otherwise or when n < 2. Intervals are closed sets, and the
claim's side is open for a strict claim ("<": d < 0) and closed for a non-strict one
("≤": d ≤ 0). So an interval of exactly [0, 0] (every seed's difference 0, e.g. both
methods perfect) makes a "≤" claim hold (equal is "at or below") and a strict "<" claim fail
(no seed shows a difference, which contradicts "smaller").

The Student-t interval holds the test starts fixed: it covers the spread between training seeds
on those starts, not the error of having drawn them from S. ``nested_bootstrap`` gives the
interval that covers both: a two-level percentile bootstrap, over the seeds and, within each
seed drawn, over its starts (deterministic: a fixed generator seed).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps

from hgd.errors import DataError

__all__ = ["CI_LEVEL", "CLAIM_VERDICTS", "VERDICTS", "floats", "nested_bootstrap", "paired_verdict", "two_level_bootstrap", "ratio_summary", "seed_summary", "verdict_word"]

#: Confidence level of every interval over seeds.
CI_LEVEL = 0.95
#: The words of a comparison's measured verdict (hgd.evaluation.verdicts), in the order tables list them.
VERDICTS = ("holds", "fails", "equivalent", "undecided")
#: The words of a claim's verdict: its parts combined by the claim's logic (verdicts.CLAIM_RULE) are never
#: "equivalent" (an equivalent part satisfies a non-strict claim and fails a strict one).
CLAIM_VERDICTS = ("holds", "fails", "undecided")


def floats(name: str, values: Any) -> np.ndarray:
    """``values`` (a non-empty 1-D sequence of numbers or None) as float64, None as NaN."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
        raise DataError(f"{name}: expected a sequence of per-seed values, got {type(values).__name__}")
    if len(values) == 0:
        raise DataError(f"{name}: no values (empty)")
    out = np.empty(len(values), dtype=np.float64)
    for i, v in enumerate(values):
        if v is None:
            out[i] = math.nan
        elif isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
            raise DataError(f"{name}[{i}]: expected a number or None, got {v!r}")
        else:
            out[i] = float(v)
    return out


def _t_interval(x: np.ndarray) -> tuple[float, float]:
    n = x.size
    half = float(sps.t.ppf(0.5 + CI_LEVEL / 2.0, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
    mean = float(x.mean())
    return mean - half, mean + half


def seed_summary(values: Any, *, nonnegative: bool, name: str = "values", upper: float | None = None) -> dict[str, Any]:
    """``{"mean", "ci": [lo, hi] or None, "per_seed", "n"}`` over training seeds (see the module doc).

    ``nonnegative`` clips the interval at 0 and refuses negative values (DataError); ``upper``
    clips it at a bound the quantity cannot exceed (1 for a fraction).
    ``mean`` is None when no value is finite.
    """
    x = floats(name, values)
    ok = np.isfinite(x)
    good = x[ok]
    if nonnegative and np.any(x[~np.isnan(x)] < 0):
        raise DataError(f"{name}: negative values for a non-negative quantity")
    ci = None
    if good.size >= 2:
        lo, hi = _t_interval(good)
        if nonnegative:
            lo, hi = max(lo, 0.0), max(hi, 0.0)
        if upper is not None:
            lo, hi = min(lo, upper), min(hi, upper)
        ci = [lo, hi]
    return {
        "mean": float(good.mean()) if good.size else None,
        "ci": ci,
        "per_seed": [None if math.isnan(v) else float(v) for v in x],
        "n": int(good.size),
    }


#: nested_bootstrap's resamples and generator seed (fixed: the same data give the same interval)
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 20190520


def nested_bootstrap(num: Any, den: Any = None, *, floor: float = 0.0, resamples: int = BOOTSTRAP_RESAMPLES,
                     seed: int = BOOTSTRAP_SEED) -> list[float] | None:
    """The 95 % two-level percentile bootstrap interval ``[lo, hi]`` of the mean over training
    seeds of a per-seed statistic of its test starts, or None when no seed has a start.

    ``num[s]`` (and ``den[s]``) are seed s's per-start values; the statistic of a seed's starts
    is ``sum(num)`` (a count, metres) or, with ``den``, ``sum(num) / max(sum(den), floor)`` (a rate:
    events per metre, covered over nominal metres; undefined at a zero denominator, and such a
    seed is left out of that resample's mean, as seed_summary leaves out a NaN). The resampling is
    two_level_bootstrap's.
    """
    nums = [np.asarray(floats(f"num[{s}]", v) if len(v) else [], dtype=np.float64) for s, v in enumerate(num)]
    dens = None if den is None else [np.asarray(floats(f"den[{s}]", v) if len(v) else [], dtype=np.float64)
                                     for s, v in enumerate(den)]
    if dens is not None and [d.size for d in dens] != [n.size for n in nums]:
        raise DataError("den: per-start values must match num's, seed by seed")

    def statistic(s: int, starts: np.ndarray) -> np.ndarray:
        top = nums[s][starts].sum(axis=1)
        if dens is None:
            return top
        bottom = np.maximum(dens[s][starts].sum(axis=1), floor)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(bottom > 0, top / np.where(bottom > 0, bottom, 1.0), math.nan)

    return two_level_bootstrap([n.size for n in nums], statistic, resamples=resamples, seed=seed)


def two_level_bootstrap(sizes: Sequence[int], statistic: Callable[[int, np.ndarray], np.ndarray], *,
                        resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> list[float] | None:
    """The 95 % two-level percentile bootstrap ``[lo, hi]`` of the mean over seeds of ``statistic(s, starts)``
    (the (m,) values of seed s at m resamples of its starts, ``starts`` an (m, sizes[s]) array of start
    indices), or None when no seed has a start. Each of the ``resamples`` draws the seeds (those with a
    start) with replacement, then, for every seed drawn (each draw afresh), its starts with replacement; a
    NaN statistic is left out of its draw's mean; the interval is the 2.5 and 97.5 percentiles of the draws'
    means. One generator, ``np.random.default_rng(seed)``, draws everything in a fixed order."""
    seeds = [s for s, n in enumerate(sizes) if n]
    if not seeds:
        return None
    rng = np.random.default_rng(seed)
    pick = rng.integers(len(seeds), size=(resamples, len(seeds)))  # slot (b, j) draws seed seeds[pick[b, j]]
    stat = np.full(pick.shape, math.nan)
    for k, s in enumerate(seeds):
        slots = np.flatnonzero(pick.ravel() == k)
        stat.ravel()[slots] = statistic(s, rng.integers(sizes[s], size=(slots.size, sizes[s])))
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(stat)
        means = np.where(ok.any(axis=1), np.where(ok, stat, 0.0).sum(axis=1) / np.maximum(ok.sum(axis=1), 1), math.nan)
    means = means[np.isfinite(means)]
    if not means.size:
        return None
    lo, hi = np.percentile(means, [50 * (1 - CI_LEVEL), 50 * (1 + CI_LEVEL)])
    return [float(lo), float(hi)]


def _decide(ci: list[float] | None, side: str, strict: bool) -> bool | None:
    if ci is None:
        return None
    lo, hi = ci if side == "less" else (-ci[1], -ci[0])  # "greater" ⇔ "less" on -d
    if hi < 0 or (not strict and hi <= 0):
        return True
    if lo > 0 or (strict and lo >= 0):
        return False
    return None


def paired_verdict(a: Any, b: Any, side: str, *, strict: bool = True) -> dict[str, Any]:
    """Paired verdict on the claim ``a < b`` (side "less") or ``a > b`` (side "greater") over seeds.

    ``a`` and ``b`` are per-seed values in the same seed order. A seed where either value is not
    finite is left out (its difference is None). ``strict=False`` reads the claim as ``a ≤ b``
    (``a ≥ b``). Returns ``{"holds": True|False|None, "diff": seed_summary of a - b (not clipped),
    "side", "strict"}``; the rule is in the module doc.
    """
    if side not in ("less", "greater"):
        raise DataError(f"side: expected 'less' or 'greater', got {side!r}")
    xa, xb = floats("a", a), floats("b", b)
    if xa.size != xb.size:
        raise DataError(f"b: {xb.size} per-seed values do not match a's {xa.size}")
    both = np.isfinite(xa) & np.isfinite(xb)
    d = np.where(both, xa - np.where(both, xb, 0.0), math.nan)
    diff = seed_summary(d, nonnegative=False, name="a - b")
    return {"holds": _decide(diff["ci"], side, strict), "diff": diff, "side": side, "strict": strict}


def ratio_summary(num: Any, den: Any) -> dict[str, Any]:
    """Per-seed ratios ``num_s / den_s`` of non-negative quantities, summarised over seeds.

    A seed with ``den = 0 < num`` has ratio inf (kept in per_seed, counted in ``n_inf``), one with
    ``0 / 0`` or a missing value has None; both are left out of the mean and interval, which
    are the seed_summary (clipped at 0) of the finite ratios. ``pooled`` is the ratio of the
    means over the seeds where both are defined (inf when only the denominator's mean is 0,
    None when both are 0 or no seed has both).
    """
    xn, xd = floats("num", num), floats("den", den)
    if xn.size != xd.size:
        raise DataError(f"den: {xd.size} per-seed values do not match num's {xn.size}")
    if np.any(xn[~np.isnan(xn)] < 0) or np.any(xd[~np.isnan(xd)] < 0):
        raise DataError("num, den: ratios are of non-negative quantities only")
    both = np.isfinite(xn) & np.isfinite(xd)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(both, xn / np.where(both, xd, 1.0), math.nan)
        mn, md = (float(xn[both].mean()), float(xd[both].mean())) if both.any() else (0.0, 0.0)
    out = seed_summary(r, nonnegative=True, name="ratio")
    out["n_inf"] = int(np.count_nonzero(np.isinf(r)))
    out["pooled"] = None if md == 0 and mn == 0 else (math.inf if md == 0 else mn / md)
    return out


def verdict_word(verdict: Any) -> str:
    """"holds", "fails", "equivalent" or "undecided": the one word for a verdict.

    ``verdict`` is a claim or comparison dict (its ``"verdict"`` word, else its ``"holds"``:
    files written before the four-word verdicts), a word, or holds itself (True / False /
    None). Anything else (a missing claim, say ``{}``) is "undecided".
    """
    if isinstance(verdict, Mapping):
        verdict = verdict.get("verdict", verdict.get("holds"))
    if isinstance(verdict, str) and verdict in VERDICTS:
        return verdict
    return {True: "holds", False: "fails"}.get(verdict, "undecided") if isinstance(verdict, bool) else "undecided"
