"""R1's summary of a learning curve: its mean height over the label range every method covers.

Per seed, each method's curve (points with a finite rate; points sharing a label count
averaged) is read as the piecewise-linear function of labels through its points, and
summarised by its mean height over the seed's common window [the largest of the methods' first
label counts, the smallest of their last label counts] (its integral over the window divided
by the width; its value at the point when the window is one point). It is the label range
every method's curve reached in that seed, so every seed whose curves all have a finite point
and overlap has a value (the methods' first novices, all trained on D_BC, share the first label
count, so any seed with curves of two or more points does), and nothing is extrapolated: neither
a longer nor a shorter curve is favoured. An optional floor ``from_labels`` raises the window's
start (NaN and a None window where it then is empty).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hgd.errors import DataError
from hgd.evaluation.stats import floats

__all__ = ["curve_window_means"]


def _curve_points(curve: Any, rate: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(curve, (list, tuple)):
        raise DataError(f"{where}: expected a list of curve points, got {type(curve).__name__}")
    cols: dict[str, list] = {"labels": [], rate: []}
    for i, point in enumerate(curve):
        for key, col in cols.items():
            if not isinstance(point, Mapping) or key not in point:
                raise DataError(f"{where}[{i}]: missing key {key!r}")
            col.append(point[key])
    lab = floats(f"{where} labels", cols["labels"]) if curve else np.empty(0)
    val = floats(f"{where} {rate}", cols[rate]) if curve else np.empty(0)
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
    curves: Mapping[str, list], rate: str, from_labels: float | None = None
) -> tuple[dict[str, list[float]], list[list[float] | None]]:
    """R1's per-seed curve summary: ``({method: [mean rate in the window, per seed]}, windows)``.

    ``curves`` maps each method to its per-seed curves (lists of points with "labels" and
    ``rate``); ``windows`` holds each seed's common label window [lo, hi] (None when empty, and
    the means are NaN). The rule is in the module doc; ``from_labels`` floors the window's start.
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
            floor = [] if from_labels is None else [float(from_labels)]
            lo = max(floor + [float(x[0]) for x, _ in pts.values()])
            hi = min(float(x[-1]) for x, _ in pts.values())
        windows.append([lo, hi] if lo <= hi else None)
        for m, (x, y) in pts.items():
            means[m].append(_window_mean(x, y, lo, hi) if lo <= hi else math.nan)
    return means, windows
