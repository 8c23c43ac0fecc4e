"""Main effects of two-level factors in a replicated (fractional) factorial study, and claim counts per level.

Rule. Each condition c of the design has per-seed values y_cs (s = its training seeds). For a
factor f with levels (low, high), the main effect is

    E_f = mean over the conditions at `high` of ȳ_c  −  mean over the conditions at `low` of ȳ_c

(ȳ_c the mean over c's finite per-seed values). In a 2^(5-1) resolution-V half fraction each
level holds 8 of the 16 conditions and E_f is unconfounded with every other main effect and
two-factor interaction (it is aliased with the four-factor interaction of the other factors).
Its 95 % interval is the Student-t interval from the seeds' replication, with the within-
condition variance pooled over the conditions:

    s_p² = Σ_c (n_c − 1) s_c² / Σ_c (n_c − 1),   SE² = s_p² · (Σ_high 1/n_c / k_high² + Σ_low 1/n_c / k_low²),
    E_f ± t_{0.975, Σ_c (n_c − 1)} · SE

(k the number of conditions counted at a level, n_c the finite seeds of c; with equal n this is
the textbook interval of a replicated factorial). It measures seed-to-seed noise only: the
conditions themselves are the fixed design points. A condition without a finite value is left
out; with no degrees of freedom (every condition has one seed) the interval is None.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps

from hgd.errors import DataError
from hgd.evaluation.stats import CI_LEVEL, CLAIM_VERDICTS, floats, verdict_word

__all__ = ["EFFECT_RULE", "best_other_difference", "claim_counts", "main_effect", "main_effects"]

#: The interval's rule in one sentence, for tables.
EFFECT_RULE = ("Main effect of a factor: mean over the conditions at its second level minus mean over those at its "
               "first (condition means over seeds); 95 % Student-t interval from the seeds' replication, within-"
               "condition variance pooled over the conditions (df = Σ (seeds − 1)).")


def _levels(factor: str, pair: Sequence[str]) -> tuple[str, str]:
    if isinstance(pair, str) or len(pair) != 2 or pair[0] == pair[1]:
        raise DataError(f"factor {factor!r}: expected two distinct level names (low, high), got {pair!r}")
    return str(pair[0]), str(pair[1])


def main_effect(levels: Sequence[Mapping[str, str]], values: Sequence[Any], factor: str,
                low_high: Sequence[str]) -> dict[str, Any]:
    """The main effect of ``factor`` (rule in the module doc).

    ``levels[c]`` maps factor -> level name of condition c, ``values[c]`` its per-seed values (numbers
    or None). Returns ``{"low", "high", "effect", "ci", "mean_low", "mean_high", "k_low", "k_high",
    "df"}``; ``effect`` is None when a level has no condition with a finite value.
    """
    low, high = _levels(factor, low_high)
    if len(levels) != len(values):
        raise DataError(f"values: {len(values)} conditions do not match levels' {len(levels)}")
    groups: dict[str, list[np.ndarray]] = {low: [], high: []}
    for c, (lv, v) in enumerate(zip(levels, values)):
        if factor not in lv:
            raise DataError(f"condition {c}: has no level for factor {factor!r}")
        if lv[factor] not in groups:
            raise DataError(f"condition {c}: level {lv[factor]!r} of {factor!r} is neither {low!r} nor {high!r}")
        x = floats(f"values[{c}]", v)
        x = x[np.isfinite(x)]
        if x.size:
            groups[lv[factor]].append(x)
    out: dict[str, Any] = {"low": low, "high": high, "k_low": len(groups[low]), "k_high": len(groups[high]),
                           "mean_low": None, "mean_high": None, "effect": None, "ci": None, "df": 0}
    if not groups[low] or not groups[high]:
        return out
    means = {g: float(np.mean([x.mean() for x in xs])) for g, xs in groups.items()}
    effect = means[high] - means[low]
    every = groups[low] + groups[high]
    df = sum(x.size - 1 for x in every)
    out.update(mean_low=means[low], mean_high=means[high], effect=effect, df=int(df))
    if df > 0:
        pooled = sum(float(((x - x.mean()) ** 2).sum()) for x in every) / df
        se2 = pooled * sum(sum(1.0 / x.size for x in xs) / len(xs) ** 2 for xs in groups.values())
        half = float(sps.t.ppf(0.5 + CI_LEVEL / 2.0, df)) * math.sqrt(se2)
        out["ci"] = [effect - half, effect + half]
    return out


def main_effects(levels: Sequence[Mapping[str, str]], values: Sequence[Any],
                 factors: Mapping[str, Sequence[str]]) -> dict[str, dict[str, Any]]:
    """``{factor: main_effect(...)}`` for every factor of ``factors`` (factor -> (low, high))."""
    return {f: main_effect(levels, values, f, pair) for f, pair in factors.items()}


def claim_counts(levels: Sequence[Mapping[str, str]], verdicts: Sequence[Mapping[str, Any]],
                 factors: Mapping[str, Sequence[str]], claims: Sequence[str]) -> dict[str, dict[str, dict[str, dict[str, int]]]]:
    """``{factor: {level: {claim: {"holds": n, "fails": n, "undecided": n}}}}`` over the conditions.

    ``verdicts[c]`` maps claim -> anything stats.verdict_word reads (the claim's dict, its word, or
    True / False / None); a claim missing from it counts as undecided.
    """
    if len(levels) != len(verdicts):
        raise DataError(f"verdicts: {len(verdicts)} conditions do not match levels' {len(levels)}")
    out: dict[str, dict[str, dict[str, dict[str, int]]]] = {}
    for f, pair in factors.items():
        low, high = _levels(f, pair)
        out[f] = {lv: {k: dict.fromkeys(CLAIM_VERDICTS, 0) for k in claims} for lv in (low, high)}
        for c, (lv, v) in enumerate(zip(levels, verdicts)):
            if lv.get(f) not in out[f]:
                raise DataError(f"condition {c}: level {lv.get(f)!r} of {f!r} is neither {low!r} nor {high!r}")
            for k in claims:
                cell = out[f][lv[f]][k]  # an older file's "equivalent" claim is counted under its own word
                cell[verdict_word(v.get(k))] = cell.get(verdict_word(v.get(k)), 0) + 1
    return out


def best_other_difference(target: Any, others: Mapping[str, Any]) -> tuple[str, list[float | None]]:
    """(the other method with the lowest mean, per-seed ``target − that method``), paired by seed.

    A seed where either value is not finite gives None; ties go to the first method listed.
    """
    if not others:
        raise DataError("others: no method to compare with")
    t = floats("target", target)

    def mean(v: Any) -> float:
        x = floats("others", v)
        x = x[np.isfinite(x)]
        return float(x.mean()) if x.size else math.inf

    best = min(others, key=lambda m: mean(others[m]))
    o = floats(best, others[best])
    if o.size != t.size:
        raise DataError(f"{best}: {o.size} per-seed values do not match the target's {t.size}")
    return best, [float(a - b) if math.isfinite(a) and math.isfinite(b) else None for a, b in zip(t, o)]
