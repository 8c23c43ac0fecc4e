"""The report's first screen: what the paper reported, what we measured and the verdict, per claim,
one sentence on which method does best on what, and the learning curves.

Everything here is read from results.json's own figures (pipeline.results); nothing is decided
here that the claims (hgd.evaluation.claims) did not decide.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hgd.algorithms.methods import display_name
from hgd.evaluation.stats import verdict_word
from pipeline.markdown import fmt, interval, table


def _get(data: Any, *keys: str) -> Any:
    for key in keys:
        data = data.get(key) if isinstance(data, Mapping) else None
    return data


def _diff(numbers: Mapping, quantity: str, pair: str) -> str:
    return interval(_get(numbers, quantity, pair, "diff"))


def paper_line(claim: str, paper: Mapping) -> str:
    """What the paper reported for `claim`, from its own numbers (hgd/evaluation/paper_results.json)."""
    d, s = paper.get("driving", {}), paper.get("safety", {})
    if claim == "R1":
        return "HG-DAgger's learning curves at or below DAgger's and BC's (Figs. 3–4)"
    if claim == "R2":
        return (f"from P̂′ {fmt(_get(s, 'outside', 'collision_rate'))} vs {fmt(_get(s, 'inside', 'collision_rate'))} "
                f"collisions /m and {fmt(_get(s, 'outside', 'departure_rate'))} vs {fmt(_get(s, 'inside', 'departure_rate'))} "
                "departures /m (Table I)")
    if claim == "R3":
        return f"τ ≈ {fmt(paper.get('tau'))} near-optimal for classifying free vs occupied space (Fig. 8)"
    if claim == "R4":
        return "Bhattacharyya " + " < ".join(f"{display_name(m)} {fmt(_get(d, m, 'bhattacharyya'))}"
                                             for m in ("hgdagger", "dagger", "bc"))
    return (f"HG-DAgger {_get(d, 'hgdagger', 'collisions')} collisions, {_get(d, 'hgdagger', 'departures')} "
            "departures in its 5,000 test samples (Table II)")


def measured_line(claim: str, numbers: Mapping) -> str:
    """The figures a claim's verdict rests on, mean [95 % interval over seeds]."""
    if claim == "R1":
        return (f"collisions /m HG-DAgger − DAgger {_diff(numbers, 'collision_rate', 'hgdagger-dagger')}, "
                f"− BC {_diff(numbers, 'collision_rate', 'hgdagger-bc')}")
    if claim == "R2":
        return (f"P̂′ − P̂: collisions /m {_diff(numbers, 'collision_rate', 'outside-inside')}, departures /m "
                f"{_diff(numbers, 'departure_rate', 'outside-inside')}")
    if claim == "R3":
        return (f"τ {interval(numbers.get('tau'))}, optimum {interval(numbers.get('optimum'))}, "
                f"abs log2(τ/optimum) {interval(numbers.get('abs_log2_ratio'))}")
    if claim == "R4":
        return ", ".join(f"{display_name(m)} {interval(numbers.get(m))}" for m in ("hgdagger", "dagger", "bc"))
    return "collisions + departures per seed: " + ", ".join(
        f"{display_name(m)} {interval(_get(numbers, m, 'events'))}" for m in ("hgdagger", "dagger", "bc")
        if _get(numbers, m, "events") is not None) if numbers else ""


def best_sentence(results: Mapping) -> str:
    """Which method has the lowest mean collision rate, departure rate and Bhattacharyya distance on the
    final test drives (means over seeds; whether a difference is decided is the claims' verdicts)."""
    methods = results.get("methods", {})
    parts = []
    for key, what in (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"),
                      ("bhattacharyya", "Bhattacharyya distance to the human")):
        means = {m: _get(d, "final", key, "mean") for m, d in methods.items()}
        means = {m: v for m, v in means.items() if isinstance(v, (int, float))}
        if len(means) < 2:
            continue
        ranked = sorted(means, key=lambda m: means[m])
        ties = [m for m in ranked if means[m] == means[ranked[0]]]
        lead = " and ".join(display_name(m) for m in ties)
        runner = next((m for m in ranked if m not in ties), None)
        tail = f" (next {display_name(runner)}, {fmt(means[runner])})" if runner else ""
        parts.append(f"{what}: {lead} ({fmt(means[ranked[0]])}){tail}")
    if not parts:
        return ""
    starts = _get(next(iter(methods.values()), {}), "final", "collision_rate", "starts")
    on = f"{starts} test starts per seed" if starts else "the test drives"
    return (f"**Lowest mean on the final novices' drives ({on}, mean over {len(results.get('seeds', []))} seeds)** — "
            + "; ".join(parts) + ". Whether a difference is decided is the verdict's, in the table above.")


def first_screen(results: Mapping, paper: Mapping, curves_figure: str | None) -> list[str]:
    """The table of claims, the best-method sentence and the learning-curve figure (a run without the
    paper's three methods has no verdicts, and says why instead of the table)."""
    claims = results.get("claims", {})
    if claims and all("statement" in c for c in claims.values()):
        rows = [[f"**{k}**", paper_line(k, paper), measured_line(k, c.get("numbers") or {}), f"**{verdict_word(c)}**"]
                for k, c in claims.items()]
        lines = [table(["claim", "what the paper reported", "what we measured (mean [95 % interval over seeds])",
                        "verdict"], rows), ""]
    else:
        lines = ["**No verdicts:** " + " ".join(sorted({str(c.get("sentence", "")) for c in claims.values()})), ""]
    lines += [best_sentence(results), ""]
    if curves_figure:
        lines += [f"![Learning curves: mean over seeds, bars the 95 % interval]({curves_figure})", ""]
    return lines
