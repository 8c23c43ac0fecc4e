"""Verdicts on the paper's claims from per-seed results of bc, dagger and hgdagger.

Statistics (hgd.evaluation.stats): every interval is the two-sided 95 % Student-t interval
over training seeds of the per-seed values (clipped at 0 for non-negative quantities;
None/NaN/inf seeds left out, ``n`` counts the rest; None with fewer than 2). A paired claim
"a < b" judges the per-seed differences a_s - b_s (hgd.evaluation.verdicts.compare): its measured
``verdict`` holds when their interval lies entirely on the claim's side, fails when it lies entirely
on the other side, is equivalent when otherwise its 90 % interval lies within ±δ (δ: the quantity's
relative margin ``margins`` times this run's mean of the group the claim puts higher,
hgd.evaluation.margins), and is undecided otherwise or with n < 2. Its ``outcome`` for the claim
follows hgd.evaluation.verdicts.CLAIM_RULE: equivalent satisfies a non-strict part and fails a
strict one; a part that cannot discriminate here is ``measurable: false`` and left out. An interval
of exactly [0, 0] makes a "≤" claim hold and a "<" claim fail. Each comparison also carries
``p_improvement``, the share of seeds on the claim's side.

Each claim: ``verdict`` (holds / fails / undecided), ``holds`` (True / False / None) and, when
undecided, ``seeds_needed`` (80 % power at the observed effect; None: unknown, or beyond the cap with
``seeds_needed_more_than``) with ``decision_likely``.

Input ``results`` (a plain dict; one entry per training seed in every per-seed list)::

    {"seeds": [1, 2, 3, 4, 5],
     "methods": {"bc" | "dagger" | "hgdagger": {
         "curve": [[{"labels": int, "collision_rate": float, "departure_rate": float, ...}, ...],
                   ...],                  # per seed: the learning curve N_1..N_{K+1}
         "final": [{"collisions": int, "departures": int, "collision_rate": float,
                    "departure_rate": float, ...}, ...],        # per seed, test drives
         "bhattacharyya": [float, ...]}},  # per seed, vs the simulated human on matched drives
     "risk": [{"tau": float,              # per seed, HG-DAgger's learned threshold
               "safety": {"inside" | "outside": {"collision_rate": float, "departure_rate": float,
                                                 "departure_duration_s": float}},
               "classification": {"best_threshold_balanced_accuracy": float, "on_edge": bool}},
              ...]}

Rates and durations may be None or NaN (a group with no metres, or no departure); extra keys
are ignored.

Rules, one per claim:

* R1 — per seed, each method's curve is summarised by its mean height over the label range
  every method's curve covers in that seed, [the latest first label count, the earliest last
  label count] (hgd.evaluation.curves: piecewise linear, no extrapolation; every seed whose
  curves overlap has a value, a seed whose method gathered fewer labels included). Paired "≤"
  comparisons HG-DAgger vs DAgger and vs BC, for collision and departure rate, combined.
  ``from_labels`` (optional) floors the window's start, e.g. at the paper's 12,000.
* R2 — per seed, outside − inside P̂ for collision rate, departure rate and mean departure
  duration, each a strict "greater" verdict; a seed whose inside or outside value is missing
  (no metres driven, or no departure for the duration) is left out of that quantity only.
  The three combined. Ratios outside/inside are reported (inf when inside is 0 < outside,
  counted and left out of the ratio's interval).
* R3 — per seed |log2(τ / optimum)|, the optimum being the balanced-accuracy-best threshold;
  holds if the interval's upper end ≤ 1 (within a factor 2), fails if its lower end > 1,
  undecided otherwise, with n < 2, or when the optimum lies on the threshold grid's edge in
  any seed (the true optimum may lie beyond the grid; seeds_needed None: a wider grid, not more
  seeds, decides it). A non-positive τ or optimum is left out. It is a bound, never equivalent;
  seeds_needed: the seeds at which the test against 1 reaches 80 % power. ``signed_log2`` (log2 τ /
  optimum over seeds), ``direction`` ("below" / "above" when its interval lies below / above 0, else
  "either") and the shares of seeds below, above and within a factor 2 give its direction.
* R4 — strict paired verdicts on the Bhattacharyya distance: HG-DAgger < DAgger and
  DAgger < BC, combined (an equivalent part fails: the claimed order is absent at ±δ).
* final — per seed, collisions + departures of HG-DAgger's final novice on the test drives;
  holds when every counted seed has 0 (and n ≥ 2), fails when the interval of the per-seed
  events lies above 0, undecided otherwise (seeds_needed: the seeds at which that interval would
  lie above 0). Never equivalent. DAgger's and BC's counts are reported beside it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hgd.algorithms.methods import BC, DAGGER, HGDAGGER, PAPER_METHODS, display_name
from hgd.errors import DataError
from hgd.evaluation.config import equivalence_margins
from hgd.evaluation.curves import curve_window_means
from hgd.evaluation.stats import floats, ratio_summary, seed_summary, verdict_word
from hgd.evaluation.claim_text import comparisons, fmt_value, interval_text, margins_used, outcome_text, paired_text
from hgd.evaluation.margins import MARGIN_RULE, margin
from hgd.evaluation.verdicts import CLAIM_RULE, combine, compare, needed_fields, needed_text

__all__ = ["METHODS", "CLAIMS", "DECISION_RULE", "claims", "comparisons", "curve_window_means", "margins_text",
           "margins_used", "summary_text"]

METHODS = PAPER_METHODS  # the claims compare the paper's three
CLAIMS = ("R1", "R2", "R3", "R4", "final")
_NAME = {m: display_name(m) for m in PAPER_METHODS}
_RATES = {"collision_rate": "collision rate", "departure_rate": "departure rate"}
_SAFETY = {**_RATES, "departure_duration_s": "departure duration"}
_TOPIC = {"R1": "learning curves", "R2": "safety outside P̂", "R3": "τ near-optimal",
          "R4": "Bhattacharyya order", "final": "no collision or departure"}

DECISION_RULE = (
    "Decision rule: each claim is judged on per-seed values of the same training seeds (paired: "
    "same seed, same layouts and starts) with 95 % Student-t intervals over seeds; a comparison holds when the "
    "interval lies entirely on the claim's side, fails when it lies entirely on the other side, is equivalent "
    "when otherwise its 90 % interval lies within ±δ, and is undecided otherwise or with fewer than two seeds "
    "(R3: the interval of |log2(τ/optimum)| against 1; final: every seed at 0 events, against an interval of "
    "events above 0). " + CLAIM_RULE + " P(better): the share of seeds on the claim's side (ties 1/2), "
    "with a 95 % bootstrap interval. R1 averages each curve over the label range every method's curve covers "
    "in that seed. " + MARGIN_RULE
)
_MARGIN_LABELS = {"collision_rate": "collisions /m", "departure_rate": "departures /m",
                  "bhattacharyya": "Bhattacharyya", "safety.collision_rate": "P̂′ − P̂ collisions /m",
                  "safety.departure_rate": "P̂′ − P̂ departures /m",
                  "safety.departure_duration_s": "P̂′ − P̂ departure duration s"}


def _statements(from_labels: float | None) -> dict[str, str]:
    tested = ("tested over the label range all three curves cover" if from_labels is None
              else f"tested from {from_labels:,.0f} labels on")
    return {
        "R1": "HG-DAgger's learning curves lie at or below DAgger's and BC's (the paper: from 12,000 expert labels "
        f"on; {tested}), in both collision rate and road-departure rate.",
        "R2": "The novice initialised outside the estimated permitted set P̂ (doubt > τ) is less safe "
        "than inside it: larger collision rate, road-departure rate and departure duration.",
        "R3": "The doubt threshold τ learned by HG-DAgger is near-optimal for classifying free vs "
        "occupied space (tested as: within a factor 2 of the balanced-accuracy optimum).",
        "R4": "HG-DAgger's steering is the most human-like: Bhattacharyya distance to the human "
        "HG-DAgger < DAgger < BC.",
        "final": "HG-DAgger's final novice has no collisions and no road departures on the test drives.",
    }


# --------------------------------------------------------------------------
# Input access
# --------------------------------------------------------------------------


def _get(d: Any, key: str, where: str) -> Any:
    if not isinstance(d, Mapping):
        raise DataError(f"{where}: expected a dict, got {type(d).__name__}")
    if key not in d:
        raise DataError(f"{where}: missing key {key!r}")
    return d[key]


def _per_seed(d: Any, key: str, where: str, n: int) -> list:
    v = _get(d, key, where)
    if not isinstance(v, (list, tuple)) or len(v) != n:
        got = len(v) if isinstance(v, (list, tuple)) else type(v).__name__
        raise DataError(f"{where}[{key!r}]: expected a list of {n} per-seed entries, got {got}")
    return list(v)


def _column(rows: list, path: tuple[str, ...], where: str) -> list:
    out = []
    for i, row in enumerate(rows):
        v, w = row, f"{where}[{i}]"
        for k in path:
            v, w = _get(v, k, w), f"{w}[{k!r}]"
        out.append(v)
    return out


# --------------------------------------------------------------------------
# Sentences
# --------------------------------------------------------------------------


def _joint(tests: Mapping[str, Mapping[str, Any]], numbers: dict, head: str, ok: str) -> dict[str, Any]:
    """A claim made of several comparisons (verdicts.combine); sentence = head + outcome."""
    return {**combine(tests.values()), "numbers": numbers, "sentence": head + outcome_text(tests, ok) + "."}


def _single(holds: bool | None, values: Any, null: float, decidable: bool = True, side: str = "less",
            strict: bool = True) -> dict[str, Any]:
    """A one-test claim's verdict fields: holds / fails, or undecided with the seeds at which the test of
    ``values`` against ``null`` would decide with 80 % power (None when ``decidable`` is False)."""
    if holds is not None:
        return {"verdict": verdict_word(holds), "holds": holds}
    return {"verdict": "undecided", "holds": None,
            **(needed_fields(values, null=null, side=side, strict=strict) if decidable else {"seeds_needed": None})}


def _n(tests: Mapping[str, Mapping[str, Any]]) -> int:
    return min(t["diff"]["n"] for t in tests.values())


def _compare(a: Any, b: Any, side: str, relative: float, *, strict: bool, events: bool,
             reference: str) -> dict[str, Any]:
    """compare() with δ = relative × this run's mean of the group the claim puts higher (``b`` for "less",
    ``a`` for "greater"), which the comparison records as ``margin_rule``."""
    rule = {**margin(relative, b if side == "less" else a), "reference": reference}
    return {**compare(a, b, side, strict=strict, margin=rule["delta"], events=events), "margin_rule": rule}


# --------------------------------------------------------------------------
# The claims
# --------------------------------------------------------------------------


def _r1(methods: Mapping, from_labels: float | None, margins: Mapping[str, float]) -> dict[str, Any]:
    numbers: dict[str, Any] = {"from_labels": from_labels}
    tests: dict[str, Any] = {}
    for rate, word in _RATES.items():
        means, windows = curve_window_means({m: methods[m]["curve"] for m in METHODS}, rate, from_labels)
        numbers[rate] = {m: seed_summary(means[m], nonnegative=True, name=f"{m} {rate}") for m in METHODS}
        numbers[rate]["windows"] = windows
        for base in (DAGGER, BC):
            t = _compare(means[HGDAGGER], means[base], "less", margins[rate], strict=False, events=True, reference=base)
            numbers[rate][f"{HGDAGGER}-{base}"] = tests[f"{word} vs {_NAME[base]}"] = t
    d = [numbers[r][f"{HGDAGGER}-{b}"] for b in (DAGGER, BC) for r in _RATES]
    floor = "" if from_labels is None else f" from {from_labels:,.0f} labels on"
    if all(x["diff"]["n"] == 0 for x in d):
        return {"verdict": "undecided", "holds": None, "seeds_needed": None, "numbers": numbers,
                "sentence": f"No seed has overlapping learning curves of all three methods{floor}, so R1 could not "
                "be measured."}
    head = (f"Averaged over each seed's common label window (the label range all three curves cover{floor}; "
            f"{_n(tests)} seeds), HG-DAgger − DAgger was {paired_text(d[0], 'collisions/m')} and "
            f"{paired_text(d[1], 'departures/m')}, and HG-DAgger − BC {paired_text(d[2], 'collisions/m')} and "
            f"{paired_text(d[3], 'departures/m')}")
    return _joint(tests, numbers, head, "so HG-DAgger's curves lie at or below both baselines")


def _r2(risk: list, margins: Mapping[str, float]) -> dict[str, Any]:
    numbers: dict[str, Any] = {}
    tests: dict[str, Any] = {}
    for key, word in _SAFETY.items():
        g = {side: _column(risk, ("safety", side, key), "risk") for side in ("inside", "outside")}
        t = tests[word] = _compare(g["outside"], g["inside"], "greater", margins[f"safety.{key}"], strict=True,
                                   events=key != "departure_duration_s", reference="outside")
        numbers[key] = {
            "inside": seed_summary(g["inside"], nonnegative=True, name=f"inside {key}"),
            "outside": seed_summary(g["outside"], nonnegative=True, name=f"outside {key}"),
            "outside-inside": t,
            "ratio": ratio_summary(g["outside"], g["inside"]),
        }
    iv = [f"{interval_text(numbers[k]['outside-inside']['diff'])} (n = {numbers[k]['outside-inside']['diff']['n']})"
          for k in _SAFETY]
    ratios = []
    for k in _SAFETY:
        r = numbers[k]["ratio"]
        ratios.append(f"{fmt_value(r['mean'])}×" + (f" (∞ in {r['n_inf']} seed(s))" if r["n_inf"] else ""))
    head = ("Outside minus inside P̂ (n: the seeds where both groups have the quantity), the collision rate differed "
            f"by {iv[0]} /m, the "
            f"departure rate by {iv[1]} /m and the departure duration by {iv[2]} s (mean ratios outside/inside "
            f"{', '.join(ratios)})")
    return _joint(tests, numbers, head, "all three are larger outside, as the paper reports")


def _r3(risk: list, seeds: list) -> dict[str, Any]:
    tau = floats("risk tau", _column(risk, ("tau",), "risk"))
    opt = floats("risk optimum", _column(risk, ("classification", "best_threshold_balanced_accuracy"), "risk"))
    edge = _column(risk, ("classification", "on_edge"), "risk")
    with np.errstate(divide="ignore", invalid="ignore"):
        signed = np.where((tau > 0) & (opt > 0), np.log2(tau / opt), math.nan)
    logf = np.abs(signed)
    s = seed_summary(logf, nonnegative=True, name="|log2(tau/optimum)|")
    sg = seed_summary(signed, nonnegative=False, name="log2(tau/optimum)")
    ok = signed[np.isfinite(signed)]
    shares = {f"share_{k}": (float(v.mean()) if ok.size else None)
              for k, v in (("below", ok < 0), ("above", ok > 0), ("within_factor_2", np.abs(ok) <= 1))}
    ci = sg["ci"]
    direction = "either" if ci is None or (ci[0] <= 0 <= ci[1]) else ("below" if ci[1] < 0 else "above")
    edge_seeds = [seed for seed, e in zip(seeds, edge) if bool(e)]
    if edge_seeds:
        verdict = _single(None, logf, 1.0, decidable=False)
        tail = (f"but the optimum lies on the edge of the threshold grid in seed(s) {', '.join(map(str, edge_seeds))}, "
                "so the true optimum may lie beyond it and R3 is undecided (a wider grid, not more seeds, would decide)")
    else:
        ci_abs = s["ci"]
        holds = None if ci_abs is None else (True if ci_abs[1] <= 1 else (False if ci_abs[0] > 1 else None))
        verdict = _single(holds, logf, 1.0, side="less", strict=False)
        tail = {True: "so τ is within a factor 2 of the optimum",
                False: "so τ is more than a factor 2 away from the optimum",
                None: "so whether τ is within a factor 2 of the optimum is undecided "
                f"({needed_text(verdict)} would decide it)"}[verdict["holds"]]
    numbers = {
        "tau": seed_summary(tau, nonnegative=True, name="tau"),
        "optimum": seed_summary(opt, nonnegative=True, name="optimum"),
        "abs_log2_ratio": s,
        "edge_seeds": edge_seeds,
    }
    where = {"below": "τ lies below the optimum", "above": "τ lies above the optimum",
             "either": "the interval of log2(τ/optimum) straddles 0"}[direction]
    counts = (f"below in {int(np.sum(ok < 0))}, above in {int(np.sum(ok > 0))} and within a factor 2 in "
              f"{int(np.sum(np.abs(ok) <= 1))} of {ok.size} seeds")
    sentence = (f"Over {s['n']} seeds τ was {interval_text(numbers['tau'])} and the balanced-accuracy optimum "
                f"{interval_text(numbers['optimum'])}; log2(τ/optimum) was {interval_text(sg)} ({where}: {counts}) and "
                f"|log2(τ/optimum)| {interval_text(s)} (≤ 1 is within a factor 2), {tail}.")
    return {**verdict, "numbers": numbers, "signed_log2": sg, "direction": direction, **shares, "sentence": sentence}


def _r4(methods: Mapping, margins: Mapping[str, float]) -> dict[str, Any]:
    b = {m: _get(methods[m], "bhattacharyya", f"methods[{m!r}]") for m in METHODS}
    numbers: dict[str, Any] = {m: seed_summary(b[m], nonnegative=True, name=f"{m} bhattacharyya") for m in METHODS}
    rel = margins["bhattacharyya"]
    tests = {
        "HG-DAgger < DAgger": _compare(b[HGDAGGER], b[DAGGER], "less", rel, strict=True, events=False,
                                       reference=DAGGER),
        "DAgger < BC": _compare(b[DAGGER], b[BC], "less", rel, strict=True, events=False, reference=BC),
    }
    numbers["hgdagger-dagger"], numbers["dagger-bc"] = tests.values()
    hg, dg = floats(f"{HGDAGGER} bhattacharyya", b[HGDAGGER]), floats(f"{DAGGER} bhattacharyya", b[DAGGER])
    with np.errstate(divide="ignore", invalid="ignore"):
        numbers["closer_than_dagger"] = seed_summary(np.where(dg > 0, 1.0 - hg / dg, math.nan), nonnegative=False)
    head = (f"The Bhattacharyya distance of steering to the simulated human was {interval_text(numbers[HGDAGGER])} for "
            f"HG-DAgger, {interval_text(numbers[DAGGER])} for DAgger and {interval_text(numbers[BC])} for BC over {_n(tests)} seeds "
            f"(paired HG-DAgger − DAgger {paired_text(tests['HG-DAgger < DAgger'])}, DAgger − BC "
            f"{paired_text(tests['DAgger < BC'])})")
    return _joint(tests, numbers, head, "so the order HG-DAgger < DAgger < BC holds")


def _final(methods: Mapping, n: int) -> dict[str, Any]:
    numbers: dict[str, Any] = {}
    for m in METHODS:
        rows = _per_seed(methods[m], "final", f"methods[{m!r}]", n)
        col = {k: _column(rows, (k,), f"methods[{m!r}]['final']") for k in ("collisions", "departures")}
        numbers[m] = {k: seed_summary(v, nonnegative=True, name=f"{m} {k}") for k, v in col.items()}
        for k in _RATES:
            numbers[m][k] = seed_summary([r.get(k) for r in rows], nonnegative=True, name=f"{m} {k}")
        events = floats(f"{m} collisions", col["collisions"]) + floats(f"{m} departures", col["departures"])
        numbers[m]["events"] = seed_summary(events, nonnegative=True, name=f"{m} events")
    ev = numbers[HGDAGGER]["events"]
    zero = sum(1 for v in ev["per_seed"] if v == 0)
    ci = ev["ci"]
    verdict = _single(None if ci is None else (True if zero == ev["n"] else (False if ci[0] > 0 else None)),
                      ev["per_seed"], 0.0)
    numbers["zero_seeds"] = zero
    tail = {True: "so the claim holds in every seed",
            False: "so HG-DAgger's final novice does collide or leave the road",
            None: f"so the claim is undecided ({needed_text(verdict)} would decide it)"}[verdict["holds"]]
    dg, bc = numbers[DAGGER], numbers[BC]
    sentence = (
        f"HG-DAgger's final novice had no collision and no departure in {zero} of {ev['n']} seeds "
        f"(collisions + departures per seed {interval_text(ev)}), against collisions and departures of "
        f"{fmt_value(dg['collisions']['mean'])} and {fmt_value(dg['departures']['mean'])} for DAgger and "
        f"{fmt_value(bc['collisions']['mean'])} and {fmt_value(bc['departures']['mean'])} for BC (means per seed); {tail}."
    )
    return {**verdict, "numbers": numbers, "sentence": sentence}


def claims(results: Mapping[str, Any], *, from_labels: float | None = None,
           margins: Mapping[str, float] | None = None) -> dict[str, dict[str, Any]]:
    """Verdicts ``{R1, R2, R3, R4, final: {"verdict", "holds", ["seeds_needed", "decision_likely"],
    "statement", "numbers", "sentence"}}`` (R3 also ``signed_log2``, ``direction`` and its shares).

    ``results`` has the structure of the module doc; ``from_labels`` optionally floors R1's window
    (None: the label range all curves cover); ``margins`` are the relative equivalence margins
    (hgd.evaluation.config.equivalence_margins; its defaults without). Bad or mismatched input
    raises DataError naming the entry.
    """
    margins = {**equivalence_margins(), **(margins or {})}
    seeds = _get(results, "seeds", "results")
    if not isinstance(seeds, (list, tuple)) or not seeds:
        raise DataError("results['seeds']: expected a non-empty list of training seeds")
    n = len(seeds)
    methods = _get(results, "methods", "results")
    for m in METHODS:
        entry = _get(methods, m, "results['methods']")
        for key in ("curve", "final", "bhattacharyya"):
            _per_seed(entry, key, f"results['methods'][{m!r}]", n)
    risk = _per_seed(results, "risk", "results", n)
    out = {
        "R1": _r1(methods, from_labels, margins),
        "R2": _r2(risk, margins),
        "R3": _r3(risk, list(seeds)),
        "R4": _r4(methods, margins),
        "final": _final(methods, n),
    }
    statements = _statements(from_labels)
    keep = ("verdict", "holds", "measurable", "seeds_needed", "seeds_needed_more_than", "decision_likely",
            "signed_log2", "direction", "share_below", "share_above", "share_within_factor_2")
    return {k: {**{f: v[f] for f in keep if f in v}, "statement": statements[k], "numbers": v["numbers"],
                "sentence": v["sentence"]} for k, v in out.items()}


def margins_text(margins: Mapping[str, float] | None = None) -> str:
    """"Relative margins used: ... for each quantity" (the defaults without ``margins``)."""
    m = {**equivalence_margins(), **(margins or {})}
    return ("Relative margins used (δ = the share × this run's mean of the higher group; each comparison's δ is in "
            "results.json): " + "; ".join(f"{_MARGIN_LABELS.get(k, k)} {v:.3g}" for k, v in m.items()) + ".")


def summary_text(claims_dict: Mapping[str, Mapping[str, Any]], margins: Mapping[str, float] | None = None) -> str:
    """A short markdown paragraph: each claim's verdict and sentence, then the decision rule and the margins."""
    parts = []
    for k in CLAIMS:
        c = _get(claims_dict, k, "claims")
        parts.append(f"**{k} ({_TOPIC[k]}) {verdict_word(c)}:** {c['sentence']}")
    return ("**The paper's claims, as measured here.** " + " ".join(parts) + "\n\n" + DECISION_RULE + " "
            + margins_text(margins) + "\n")
