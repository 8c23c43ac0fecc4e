"""The words of the claims' verdicts (hgd.evaluation.claims): numbers with their intervals, and what a
claim's parts came to, in one sentence; and the paired comparisons inside a claim's numbers."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from hgd.evaluation.verdicts import needed_text

__all__ = ["comparisons", "fmt_value", "interval_text", "margins_used", "outcome_text", "paired_text"]


def fmt_value(x: float | None) -> str:
    """A number in 3 significant digits, "∞" or "n/a"."""
    if x is None:
        return "n/a"
    return "∞" if math.isinf(x) else f"{x:.3g}"


def interval_text(s: Mapping[str, Any]) -> str:
    """"mean [lo, hi]" of a summary, or "mean (interval n/a)"."""
    ci = s["ci"]
    return f"{fmt_value(s['mean'])} [{fmt_value(ci[0])}, {fmt_value(ci[1])}]" if ci else f"{fmt_value(s['mean'])} (interval n/a)"


def paired_text(t: Mapping[str, Any], unit: str = "") -> str:
    """A comparison's difference and its P(better): "d [lo, hi] <unit> (P(better) p [lo, hi])"."""
    return f"{interval_text(t['diff'])}{' ' + unit if unit else ''} (P(better) {interval_text(t['p_improvement'])})"


def outcome_text(tests: Mapping[str, Mapping[str, Any]], ok: str) -> str:
    """"; <ok>" when every measurable part holds outright, else what each part's outcome is (no final period)."""
    silent = [k for k, t in tests.items() if not t.get("measurable", True)]
    live = {k: t for k, t in tests.items() if k not in silent}
    by = {w: [k for k, t in live.items() if t["outcome"] == w and t["verdict"] != "equivalent"]
          for w in ("fails", "undecided")}
    at = [k for k, t in live.items() if t["verdict"] == "equivalent" and t["outcome"] == "holds"]
    absent = [k for k, t in live.items() if t["verdict"] == "equivalent" and t["outcome"] == "fails"]
    parts = ([f"it fails for {', '.join(by['fails'])}"] if by["fails"] else []) + (
        [f"the claimed difference is absent for {', '.join(absent)} (equivalent within ±δ, so this strict part "
         "fails)"] if absent else []) + (
        [f"equivalent within ±δ for {', '.join(at)}, which satisfies 'at or below'"] if at else []) + (
        ["undecided for " + ", ".join(f"{k} ({needed_text(live[k])} would decide it)" for k in by["undecided"])]
        if by["undecided"] else []) + (
        ["not measurable here for " + ", ".join(f"{k} (no event, or undefined, in {tests[k]['no_event_share']:.0%} "
                                                 "of the seeds)" for k in silent) + ", left out"] if silent else [])
    if not live:
        parts.append("no part is measurable here, so the claim is undecided")
    return "; " + "; ".join(parts) if parts and (by["fails"] or by["undecided"] or absent or at or silent) else f"; {ok}"


def comparisons(claim: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """A claim's paired comparisons (the entries of its numbers that carry ``side``), by their path in numbers."""
    found: dict[str, Mapping[str, Any]] = {}

    def walk(node: Any, path: str) -> None:
        if isinstance(node, Mapping):
            if "side" in node and "verdict" in node:
                found[path] = node
                return
            for k, v in node.items():
                walk(v, f"{path}.{k}" if path else str(k))

    walk(claim.get("numbers") or {}, "")
    return found


def margins_used(claims_dict: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """{claim: {comparison path: its margin_rule (relative, reference, reference_mean, delta)}}."""
    return {k: {p: t["margin_rule"] for p, t in comparisons(c).items() if "margin_rule" in t}
            for k, c in claims_dict.items()}
