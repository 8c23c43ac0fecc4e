"""Verdicts on the paper's claims from per-seed results of bc, dagger and hgdagger.

Statistics (hgd.evaluation.stats): every interval is the two-sided 95 % Student-t interval
over training seeds of the per-seed values (clipped at 0 for non-negative quantities;
None/NaN/inf seeds left out, ``n`` counts the rest; None with fewer than 2). A paired claim
"a < b" judges the per-seed differences a_s - b_s: it holds when their interval lies entirely
on the claim's side, fails when it lies entirely on the other side, and is undecided (None)
otherwise or with n < 2. An interval of exactly [0, 0] makes a "≤" claim hold and a "<" claim
fail.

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

* R1 — per seed, each method's curve (points with a finite rate; points sharing a label count
  averaged) is read as the piecewise-linear function of labels through its points, and
  summarised by its mean height over the common window [max(12,000, the latest first label
  count of the three methods), the earliest last label count of the three] (its integral over
  the window divided by the width; its value at the point when the window is one point; NaN
  when the window is empty). The same window for all three methods and no extrapolation, so
  neither a longer nor a shorter curve is favoured. Paired "≤" verdicts HG-DAgger vs DAgger
  and vs BC, for collision and departure rate; R1 holds if all four hold, fails if any fails,
  else undecided.
* R2 — per seed, outside − inside P̂ for collision rate, departure rate and mean departure
  duration, each a strict "greater" verdict; a seed whose inside or outside value is missing
  (no metres driven, or no departure for the duration) is left out of that quantity only.
  Holds if all three hold, fails if any fails, else undecided. Ratios outside/inside are
  reported (inf when inside is 0 < outside, counted and left out of the ratio's interval).
* R3 — per seed |log2(τ / optimum)|, the optimum being the balanced-accuracy-best threshold;
  holds if the interval's upper end ≤ 1 (within a factor 2), fails if its lower end > 1,
  undecided otherwise, with n < 2, or when the optimum lies on the threshold grid's edge in
  any seed (the true optimum may lie beyond the grid). A non-positive τ or optimum is left out.
* R4 — strict paired verdicts on the Bhattacharyya distance: HG-DAgger < DAgger and
  DAgger < BC; holds if both hold, fails if either fails, else undecided.
* final — per seed, collisions + departures of HG-DAgger's final novice on the test drives;
  holds when every counted seed has 0 (and n ≥ 2), fails when the interval of the per-seed
  events lies above 0, undecided otherwise. DAgger's and BC's counts are reported beside it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hgd.algorithms.methods import PAPER_METHODS, display_name
from hgd.errors import DataError
from hgd.evaluation.stats import floats, paired_verdict, ratio_summary, seed_summary, verdict_word

__all__ = ["METHODS", "CLAIMS", "DECISION_RULE", "curve_window_means", "claims", "summary_text"]

METHODS = PAPER_METHODS  # the claims compare the paper's three
CLAIMS = ("R1", "R2", "R3", "R4", "final")
_NAME = {m: display_name(m) for m in PAPER_METHODS}
_RATES = {"collision_rate": "collision rate", "departure_rate": "departure rate"}
_SAFETY = {**_RATES, "departure_duration_s": "departure duration"}
_TOPIC = {"R1": "learning curves", "R2": "safety outside P̂", "R3": "τ near-optimal",
          "R4": "Bhattacharyya order", "final": "no collision or departure"}

DECISION_RULE = (
    "Decision rule: each claim is judged on per-seed values of the same training seeds (paired: "
    "same seed, same layouts and starts) with 95 % Student-t intervals over seeds; it holds when the "
    "interval lies entirely on the claim's side, fails when it lies entirely on the other side, and "
    "is undecided otherwise or with fewer than two seeds (R3: the interval of |log2(τ/optimum)| "
    "against 1; final: every seed at 0 events, against an interval of events above 0)."
)


def _statements(from_labels: float) -> dict[str, str]:
    return {
        "R1": f"HG-DAgger's learning curves lie at or below DAgger's and BC's from {from_labels:,.0f} "
        "expert labels on, in both collision rate and road-departure rate.",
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
# R1: learning curves
# --------------------------------------------------------------------------


def _curve_points(curve: Any, rate: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(curve, (list, tuple)):
        raise DataError(f"{where}: expected a list of curve points, got {type(curve).__name__}")
    lab = floats(f"{where} labels", _column(list(curve), ("labels",), where)) if curve else np.empty(0)
    val = floats(f"{where} {rate}", _column(list(curve), (rate,), where)) if curve else np.empty(0)
    if not np.all(np.isfinite(lab)):
        raise DataError(f"{where}: non-finite 'labels'")
    keep = np.isfinite(val)
    x, inv = np.unique(lab[keep], return_inverse=True)
    y = np.bincount(inv, weights=val[keep], minlength=x.size) / np.maximum(np.bincount(inv), 1)
    return x, y


def _window_mean(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> float:
    if hi == lo:
        return float(np.interp(lo, x, y))
    knots = np.unique(np.concatenate(([lo, hi], x[(x > lo) & (x < hi)])))
    v = np.interp(knots, x, y)
    return float(np.sum((v[1:] + v[:-1]) * np.diff(knots)) / 2.0 / (hi - lo))


def curve_window_means(
    curves: Mapping[str, list], rate: str, from_labels: float = 12_000
) -> tuple[dict[str, list[float]], list[list[float] | None]]:
    """R1's per-seed curve summary: ``({method: [mean rate in the window, per seed]}, windows)``.

    ``curves`` maps each method to its per-seed curves (lists of points with "labels" and
    ``rate``); ``windows`` holds each seed's common label window [lo, hi] (None when empty, and
    the means are NaN). The rule is in the module doc (R1).
    """
    n = {len(c) for c in curves.values()}
    if len(n) != 1:
        raise DataError(f"curves: methods have different numbers of seeds {sorted(n)}")
    means: dict[str, list[float]] = {m: [] for m in curves}
    windows: list[list[float] | None] = []
    for s in range(n.pop()):
        pts = {m: _curve_points(curves[m][s], rate, f"{m} curve[{s}]") for m in curves}
        if any(x.size == 0 for x, _ in pts.values()):
            lo, hi = math.inf, -math.inf
        else:
            lo = max([float(from_labels)] + [float(x[0]) for x, _ in pts.values()])
            hi = min(float(x[-1]) for x, _ in pts.values())
        windows.append([lo, hi] if lo <= hi else None)
        for m, (x, y) in pts.items():
            means[m].append(_window_mean(x, y, lo, hi) if lo <= hi else math.nan)
    return means, windows


# --------------------------------------------------------------------------
# Sentences
# --------------------------------------------------------------------------


def _f(x: float | None) -> str:
    if x is None:
        return "n/a"
    return "∞" if math.isinf(x) else f"{x:.3g}"


def _iv(s: Mapping[str, Any]) -> str:
    ci = s["ci"]
    return f"{_f(s['mean'])} [{_f(ci[0])}, {_f(ci[1])}]" if ci else f"{_f(s['mean'])} (interval n/a)"


def _all(verdicts: list[bool | None]) -> bool | None:
    if any(v is False for v in verdicts):
        return False
    return True if all(v is True for v in verdicts) else None


def _outcome(tests: Mapping[str, Mapping[str, Any]], ok: str) -> str:
    """"; <ok>" when all hold, else which tests fail and which are undecided (no final period)."""
    fail = [k for k, t in tests.items() if t["holds"] is False]
    open_ = [k for k, t in tests.items() if t["holds"] is None]
    if not fail and not open_:
        return f"; {ok}"
    parts = ([f"it fails for {', '.join(fail)}"] if fail else []) + (
        [f"undecided for {', '.join(open_)}"] if open_ else []
    )
    return "; " + " and ".join(parts)


def _joint(tests: Mapping[str, Mapping[str, Any]], numbers: dict, head: str, ok: str) -> dict[str, Any]:
    """A claim made of several tests: holds if all hold, fails if any fails; sentence = head + outcome."""
    holds = _all([t["holds"] for t in tests.values()])
    return {"holds": holds, "numbers": numbers, "sentence": head + _outcome(tests, ok) + "."}


def _n(tests: Mapping[str, Mapping[str, Any]]) -> int:
    return min(t["diff"]["n"] for t in tests.values())


# --------------------------------------------------------------------------
# The claims
# --------------------------------------------------------------------------


def _r1(methods: Mapping, from_labels: float) -> dict[str, Any]:
    numbers: dict[str, Any] = {"from_labels": from_labels}
    tests: dict[str, Any] = {}
    for rate, word in _RATES.items():
        means, windows = curve_window_means({m: methods[m]["curve"] for m in METHODS}, rate, from_labels)
        numbers[rate] = {m: seed_summary(means[m], nonnegative=True, name=f"{m} {rate}") for m in METHODS}
        numbers[rate]["windows"] = windows
        for base in ("dagger", "bc"):
            t = paired_verdict(means["hgdagger"], means[base], "less", strict=False)
            numbers[rate][f"hgdagger-{base}"] = tests[f"{word} vs {_NAME[base]}"] = t
    d = [numbers[r][f"hgdagger-{b}"]["diff"] for b in ("dagger", "bc") for r in _RATES]
    if all(x["n"] == 0 for x in d):
        return {"holds": None, "numbers": numbers, "sentence": "No seed has learning curves of all three methods "
                f"reaching {from_labels:,.0f} labels, so R1 could not be measured."}
    head = (f"Averaged over each seed's common label window from {from_labels:,.0f} labels on ({_n(tests)} seeds), "
            f"HG-DAgger − DAgger was {_iv(d[0])} collisions/m and {_iv(d[1])} departures/m, and HG-DAgger − BC "
            f"{_iv(d[2])} and {_iv(d[3])}")
    return _joint(tests, numbers, head, "so HG-DAgger's curves lie at or below both baselines")


def _r2(risk: list) -> dict[str, Any]:
    numbers: dict[str, Any] = {}
    tests: dict[str, Any] = {}
    for key, word in _SAFETY.items():
        g = {side: _column(risk, ("safety", side, key), "risk") for side in ("inside", "outside")}
        t = tests[word] = paired_verdict(g["outside"], g["inside"], "greater", strict=True)
        numbers[key] = {
            "inside": seed_summary(g["inside"], nonnegative=True, name=f"inside {key}"),
            "outside": seed_summary(g["outside"], nonnegative=True, name=f"outside {key}"),
            "outside-inside": t,
            "ratio": ratio_summary(g["outside"], g["inside"]),
        }
    iv = [f"{_iv(numbers[k]['outside-inside']['diff'])} (n = {numbers[k]['outside-inside']['diff']['n']})"
          for k in _SAFETY]
    ratios = []
    for k in _SAFETY:
        r = numbers[k]["ratio"]
        ratios.append(f"{_f(r['mean'])}×" + (f" (∞ in {r['n_inf']} seed(s))" if r["n_inf"] else ""))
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
        logf = np.where((tau > 0) & (opt > 0), np.abs(np.log2(tau / opt)), math.nan)
    s = seed_summary(logf, nonnegative=True, name="|log2(tau/optimum)|")
    edge_seeds = [seed for seed, e in zip(seeds, edge) if bool(e)]
    if edge_seeds:
        holds, tail = None, (f"but the optimum lies on the edge of the threshold grid in seed(s) "
                             f"{', '.join(map(str, edge_seeds))}, so the true optimum may lie beyond it "
                             "and R3 is undecided")
    else:
        ci = s["ci"]
        holds = None if ci is None else (True if ci[1] <= 1 else (False if ci[0] > 1 else None))
        tail = {True: "so τ is within a factor 2 of the optimum",
                False: "so τ is more than a factor 2 away from the optimum",
                None: "so whether τ is within a factor 2 of the optimum is undecided"}[holds]
    numbers = {
        "tau": seed_summary(tau, nonnegative=True, name="tau"),
        "optimum": seed_summary(opt, nonnegative=True, name="optimum"),
        "abs_log2_ratio": s,
        "edge_seeds": edge_seeds,
    }
    sentence = (f"Over {s['n']} seeds τ was {_iv(numbers['tau'])} and the balanced-accuracy optimum "
                f"{_iv(numbers['optimum'])}; |log2(τ/optimum)| was {_iv(s)} (≤ 1 is within a factor 2), {tail}.")
    return {"holds": holds, "numbers": numbers, "sentence": sentence}


def _r4(methods: Mapping) -> dict[str, Any]:
    b = {m: _get(methods[m], "bhattacharyya", f"methods[{m!r}]") for m in METHODS}
    numbers: dict[str, Any] = {m: seed_summary(b[m], nonnegative=True, name=f"{m} bhattacharyya") for m in METHODS}
    tests = {
        "HG-DAgger < DAgger": paired_verdict(b["hgdagger"], b["dagger"], "less", strict=True),
        "DAgger < BC": paired_verdict(b["dagger"], b["bc"], "less", strict=True),
    }
    numbers["hgdagger-dagger"], numbers["dagger-bc"] = tests.values()
    hg, dg = floats("hgdagger bhattacharyya", b["hgdagger"]), floats("dagger bhattacharyya", b["dagger"])
    with np.errstate(divide="ignore", invalid="ignore"):
        numbers["closer_than_dagger"] = seed_summary(np.where(dg > 0, 1.0 - hg / dg, math.nan), nonnegative=False)
    head = (f"The Bhattacharyya distance of steering to the simulated human was {_iv(numbers['hgdagger'])} for "
            f"HG-DAgger, {_iv(numbers['dagger'])} for DAgger and {_iv(numbers['bc'])} for BC over {_n(tests)} seeds "
            f"(paired HG-DAgger − DAgger {_iv(tests['HG-DAgger < DAgger']['diff'])}, DAgger − BC "
            f"{_iv(tests['DAgger < BC']['diff'])})")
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
    ev = numbers["hgdagger"]["events"]
    zero = sum(1 for v in ev["per_seed"] if v == 0)
    ci = ev["ci"]
    holds = None if ci is None else (True if zero == ev["n"] else (False if ci[0] > 0 else None))
    numbers["zero_seeds"] = zero
    tail = {True: "so the claim holds in every seed",
            False: "so HG-DAgger's final novice does collide or leave the road",
            None: "so the claim is undecided"}[holds]
    dg, bc = numbers["dagger"], numbers["bc"]
    sentence = (
        f"HG-DAgger's final novice had no collision and no departure in {zero} of {ev['n']} seeds "
        f"(collisions + departures per seed {_iv(ev)}), against collisions and departures of "
        f"{_f(dg['collisions']['mean'])} and {_f(dg['departures']['mean'])} for DAgger and "
        f"{_f(bc['collisions']['mean'])} and {_f(bc['departures']['mean'])} for BC (means per seed); {tail}."
    )
    return {"holds": holds, "numbers": numbers, "sentence": sentence}


def claims(results: Mapping[str, Any], *, from_labels: float = 12_000) -> dict[str, dict[str, Any]]:
    """Verdicts ``{R1, R2, R3, R4, final: {"holds", "statement", "numbers", "sentence"}}``.

    ``results`` has the structure of the module doc; ``from_labels`` is R1's label threshold
    (the paper's 12,000). Bad or mismatched input raises DataError naming the entry.
    """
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
        "R1": _r1(methods, from_labels),
        "R2": _r2(risk),
        "R3": _r3(risk, list(seeds)),
        "R4": _r4(methods),
        "final": _final(methods, n),
    }
    statements = _statements(from_labels)
    return {k: {"holds": v["holds"], "statement": statements[k], "numbers": v["numbers"],
                "sentence": v["sentence"]} for k, v in out.items()}


def summary_text(claims_dict: Mapping[str, Mapping[str, Any]]) -> str:
    """A short markdown paragraph: each claim's verdict and sentence, then the decision rule."""
    parts = []
    for k in CLAIMS:
        c = _get(claims_dict, k, "claims")
        parts.append(f"**{k} ({_TOPIC[k]}) {verdict_word(c['holds'])}:** {c['sentence']}")
    return "**The paper's claims, as measured here.** " + " ".join(parts) + "\n\n" + DECISION_RULE + "\n"
