"""Numbers and tables in the report's markdown: one format for every section."""

from __future__ import annotations

import math
from typing import Any


def fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf"
        if value == 0:
            return "0"
        if abs(value) >= 100:  # metres, labels, steps
            return f"{value:,.0f}"
        return f"{value:.1e}" if abs(value) < 1e-2 else f"{value:.3g}"  # rates: 2 significant digits
    return str(value)


def interval(s: dict | None) -> str:
    """mean [lo, hi] of a seed summary."""
    if not s:
        return "n/a"
    ci = s.get("ci")
    return fmt(s.get("mean")) + (f" [{fmt(ci[0])}, {fmt(ci[1])}]" if ci else "")


def intervals(s: dict | None) -> str:
    """mean [lo, hi] {lo, hi}: a seed summary's Student-t interval over seeds and, where it has
    one, its two-level bootstrap over seeds and starts (``ci_starts``) in braces."""
    boot = (s or {}).get("ci_starts")
    return interval(s) + (f" {{{fmt(boot[0])}, {fmt(boot[1])}}}" if boot else "")


def table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c if isinstance(c, str) else fmt(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def seed_range(seeds: list) -> str:
    """1, 2, 3 as 1–3 where they run on without a gap."""
    s = [int(x) for x in seeds]
    return f"{s[0]}–{s[-1]}" if len(s) > 2 and s == list(range(s[0], s[-1] + 1)) else ", ".join(map(str, s))
