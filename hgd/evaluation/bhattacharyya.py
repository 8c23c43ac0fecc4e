"""Bhattacharyya distance of steering distributions (paper Section IV-B): from samples, and from
histograms of counts that can be pooled over test starts and resampled (the two-level bootstrap)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hgd.errors import DataError
from hgd.evaluation.arrays import float_array as _float_array

__all__ = ["bhattacharyya_coefficient", "bhattacharyya_distance", "coefficient_from_counts", "distance_from_counts",
           "steering_counts"]


def _hist_edges(a: np.ndarray, b: np.ndarray, bins: Any, range: tuple[float, float] | None) -> np.ndarray:
    """Common bin edges: `bins` equal bins over `range`, or over the pooled span of a and b."""
    if isinstance(bins, (bool, np.bool_)) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise DataError(f"bins: need a positive number of bins, got {bins!r}")
    if range is None:
        lo, hi = float(min(a.min(), b.min())), float(max(a.max(), b.max()))
        if lo == hi:  # np.histogram's convention: widen a degenerate span
            lo, hi = lo - 0.5, hi + 0.5
    else:
        try:
            lo, hi = (float(v) for v in range)
        except (TypeError, ValueError):
            raise DataError(f"range: expected a pair (low, high), got {range!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
            raise DataError(f"range: need finite low < high, got ({lo}, {hi})")
    return np.linspace(lo, hi, int(bins) + 1)


def bhattacharyya_coefficient(
    a: Any, b: Any, *, bins: int = 41, range: tuple[float, float] | None = None, clip: bool = False
) -> float:
    """Bhattacharyya coefficient ``BC`` in [0, 1] between the distributions of samples ``a`` and ``b``.

    ``a`` and ``b`` are 1-D finite samples (e.g. steering angles in rad),
    possibly of different sizes. Both are binned on the same ``bins``
    equal-width bins over ``range``, or over ``[min(a ∪ b), max(a ∪ b)]`` when
    ``range`` is None (widened by ±0.5 if that span is a single point). Bins
    are half-open ``[e_i, e_{i+1})`` except the last, which is closed
    (``np.histogram``). Samples outside the edges are dropped and each
    histogram is normalised over the samples inside, giving probabilities
    p, q; ``BC = Σ_i sqrt(p_i q_i)``, clipped to [0, 1] against rounding. With
    ``clip=True`` samples are first clipped into [first edge, last edge], so
    values beyond the range (e.g. steering saturated at the world's limit)
    count in the edge bins instead of being dropped.
    """
    a_arr = _float_array("a", a, ndim=1)
    b_arr = _float_array("b", b, ndim=1)
    edges = _hist_edges(a_arr, b_arr, bins, range)
    if clip:
        a_arr, b_arr = np.clip(a_arr, edges[0], edges[-1]), np.clip(b_arr, edges[0], edges[-1])
    p, _ = np.histogram(a_arr, bins=edges)
    q, _ = np.histogram(b_arr, bins=edges)
    if p.sum() == 0:
        raise DataError("a: no sample falls inside the bin edges / range")
    if q.sum() == 0:
        raise DataError("b: no sample falls inside the bin edges / range")
    return float(coefficient_from_counts(p, q))


def steering_counts(samples: Any, *, bins: int, range: tuple[float, float]) -> np.ndarray:
    """int64 (bins,) histogram of ``samples`` on ``bins`` equal bins over ``range``, values beyond it clipped
    into the edge bins (bhattacharyya_coefficient's with clip=True): the counts a distance can be pooled from."""
    x = _float_array("samples", samples, ndim=1, allow_empty=True)
    edges = _hist_edges(np.zeros(1), np.zeros(1), bins, range)
    counts, _ = np.histogram(np.clip(x, edges[0], edges[-1]), bins=edges)
    return counts.astype(np.int64)


def coefficient_from_counts(p: Any, q: Any) -> np.ndarray:
    """BC = Σ sqrt(p q) of histograms ``p`` and ``q`` (counts along the last axis, each normalised by its
    own sum; any leading axes broadcast), clipped to [0, 1]; NaN where a histogram is empty."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    sp, sq = p.sum(axis=-1, keepdims=True), q.sum(axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        bc = np.sqrt((p / sp) * (q / sq)).sum(axis=-1)
    return np.where((sp[..., 0] > 0) & (sq[..., 0] > 0), np.clip(bc, 0.0, 1.0), np.nan)


def distance_from_counts(p: Any, q: Any) -> np.ndarray:
    """D_B = -ln BC of histograms (coefficient_from_counts): inf where BC is 0, NaN where a histogram is empty."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.maximum(-np.log(coefficient_from_counts(p, q)), 0.0) + 0.0  # + 0.0: no -0.0 at BC = 1


def bhattacharyya_distance(
    a: Any, b: Any, *, bins: int = 41, range: tuple[float, float] | None = None, clip: bool = False
) -> float:
    """Bhattacharyya distance ``D_B = -ln(BC)`` between samples ``a`` and ``b``.

    ``BC`` is :func:`bhattacharyya_coefficient` with the same arguments. ``D_B``
    is 0 for identical histograms, symmetric in (a, b), and ``inf`` when
    BC == 0 (no shared bin).
    """
    bc = bhattacharyya_coefficient(a, b, bins=bins, range=range, clip=clip)
    return math.inf if bc <= 0.0 else max(0.0, -math.log(bc))
