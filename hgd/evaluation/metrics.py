"""Evaluation metrics for HG-DAgger novices (Kelly et al., ICRA 2019).

Pure numpy/scipy functions on plain arrays:

* Bhattacharyya coefficient/distance between two samples (e.g. steering
  angles of novice and expert), by histogram (hgd.evaluation.bhattacharyya, re-exported here).
* Binary classification scores from confusion counts, where the positive
  class is *occupied* (unsafe) and the negative class is *free*, a fast
  sweep of those scores over doubt thresholds for the risk map, and the
  optimum of a score over the thresholds (flagged when it lies on an edge).
* Per-metre collision, road-departure and stall rates and departure
  durations from per-step rollout arrays.
* Mean and standard error over drives.

Every function refuses bad input (empty, mismatched, non-finite, wrongly
shaped or out-of-domain arrays) with :class:`hgd.errors.DataError`, whose
message names the argument at fault.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hgd.errors import DataError
from hgd.evaluation.arrays import bool_array as _bool_array
from hgd.evaluation.arrays import float_array as _float_array
from hgd.evaluation.bhattacharyya import bhattacharyya_coefficient, bhattacharyya_distance

__all__ = [
    "SCORE_NAMES", "EventSummary", "bhattacharyya_coefficient", "bhattacharyya_distance", "classification_scores",
    "event_summary", "mean_and_se", "optimum", "threshold_sweep",
]

#: Keys of the scores returned by :func:`classification_scores` and :func:`threshold_sweep`.
SCORE_NAMES: tuple[str, ...] = ("micro_f1", "macro_f1", "balanced_accuracy", "free_f1", "occupied_f1")


# -- binary classification: positive = occupied (unsafe), negative = free ---


def _safe_div(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, 0 where den == 0 (sklearn's zero_division=0)."""
    out = np.zeros(np.broadcast(num, den).shape, dtype=np.float64)
    np.divide(num, den, out=out, where=den > 0)
    return out


def classification_scores(tp: Any, fp: Any, fn: Any, tn: Any) -> dict[str, Any]:
    """Scores from confusion counts; occupied = positive class, free = negative.

    Arguments are non-negative finite counts (scalars or broadcastable arrays;
    weights such as pixel areas are accepted), ``n = tp + fp + fn + tn`` > 0:
    ``occupied_f1 = 2tp / (2tp + fp + fn)``, ``free_f1 = 2tn / (2tn + fn + fp)``,
    ``macro_f1`` their mean (the paper's "Average F1"), ``micro_f1 = (tp + tn) / n``
    (micro-averaged F1 over the two classes = accuracy for binary labels),
    ``balanced_accuracy = (TPR + TNR) / 2``, TPR = tp / (tp + fn), TNR = tn / (tn + fp).
    0/0: an F1 whose denominator is 0 is 0 (sklearn's zero_division=0); with one
    class absent from the truth, balanced_accuracy is the other class's recall
    (as sklearn's balanced_accuracy_score). Returns a dict keyed by
    :data:`SCORE_NAMES`: floats for scalar inputs, arrays of the broadcast shape otherwise.
    """
    arrs = []
    for name, x in (("tp", tp), ("fp", fp), ("fn", fn), ("tn", tn)):
        arr = _float_array(name, x, allow_empty=True)
        if np.any(arr < 0):
            raise DataError(f"{name}: negative counts")
        arrs.append(arr)
    try:
        tp_a, fp_a, fn_a, tn_a = np.broadcast_arrays(*arrs)
    except ValueError:
        raise DataError(
            "tp, fp, fn, tn: shapes do not broadcast: " + ", ".join(str(a.shape) for a in arrs)
        ) from None
    if tp_a.size == 0:
        raise DataError("tp, fp, fn, tn: empty arrays")
    n = tp_a + fp_a + fn_a + tn_a
    if np.any(n <= 0):
        raise DataError("tp, fp, fn, tn: total count is 0 (no samples)")

    occ_f1 = _safe_div(2 * tp_a, 2 * tp_a + fp_a + fn_a)
    free_f1 = _safe_div(2 * tn_a, 2 * tn_a + fn_a + fp_a)
    pos, neg = tp_a + fn_a, tn_a + fp_a
    tpr, tnr = _safe_div(tp_a, pos), _safe_div(tn_a, neg)
    # Average recall over the classes actually present (n > 0 so >= 1 is).
    bal = (tpr * (pos > 0) + tnr * (neg > 0)) / ((pos > 0).astype(np.float64) + (neg > 0))
    scores = {
        "micro_f1": (tp_a + tn_a) / n,
        "macro_f1": (occ_f1 + free_f1) / 2,
        "balanced_accuracy": bal,
        "free_f1": free_f1,
        "occupied_f1": occ_f1,
    }
    if tp_a.ndim == 0:
        return {k: float(v) for k, v in scores.items()}
    return scores


def threshold_sweep(doubt: Any, occupied: Any, thresholds: Any) -> dict[str, np.ndarray]:
    """Risk-map classification scores at every doubt threshold.

    ``doubt`` (finite floats) and ``occupied`` (booleans, True = occupied
    ground truth) are per-pixel arrays of the same shape; ``thresholds`` a
    non-empty finite 1-D array, in any order. At threshold τ a pixel is
    predicted *free* (in P̂ = {doubt ≤ τ}) when ``doubt <= τ``, else *occupied*.
    O(n log n + m log n): each class's doubts are sorted once, then searched.
    Returns ``"thresholds"`` (a float64 copy), the int64 counts ``"tp"``,
    ``"fp"``, ``"fn"``, ``"tn"`` and the scores of :func:`classification_scores`
    under :data:`SCORE_NAMES`, each of shape ``(m,)``.
    """
    d = _float_array("doubt", doubt)
    occ = _bool_array("occupied", occupied)
    if d.shape != occ.shape:
        raise DataError(f"occupied: shape {occ.shape} does not match doubt's shape {d.shape}")
    thr = _float_array("thresholds", thresholds, ndim=1)

    d_occ = np.sort(d[occ], kind="stable")
    d_free = np.sort(d[~occ], kind="stable")
    # side="right" counts doubt <= τ, i.e. pixels predicted free.
    fn = np.searchsorted(d_occ, thr, side="right").astype(np.int64)
    tn = np.searchsorted(d_free, thr, side="right").astype(np.int64)
    tp = d_occ.size - fn
    fp = d_free.size - tn
    out: dict[str, np.ndarray] = {"thresholds": thr.copy(), "tp": tp, "fp": fp, "fn": fn, "tn": tn}
    out.update(classification_scores(tp, fp, fn, tn))
    return out


def optimum(thresholds: Any, scores: Mapping[str, Any] | Any, key: str = "micro_f1") -> dict[str, Any]:
    """The best threshold of a score: {"threshold", "score", "at_edge"}.

    ``scores`` is either the dict from :func:`threshold_sweep` (``key`` picks
    the score) or a 1-D array of scores aligned with ``thresholds``. The best
    is the first threshold (in the given order) with the highest score;
    ``at_edge`` is True when it is the first or the last threshold of the
    grid, i.e. the grid may not contain the true optimum (widen it).
    """
    thr = _float_array("thresholds", thresholds, ndim=1)
    if isinstance(scores, Mapping):
        if key not in scores:
            raise DataError(f"key: {key!r} not in scores (have {sorted(scores)})")
        values = _float_array(f"scores[{key!r}]", scores[key], ndim=1)
    else:
        values = _float_array("scores", scores, ndim=1)
    if values.size != thr.size:
        raise DataError(f"scores: length {values.size} does not match thresholds' length {thr.size}")
    best = int(np.argmax(values))  # the first maximum
    return {"threshold": float(thr[best]), "score": float(values[best]), "at_edge": best in (0, thr.size - 1)}


# -- trajectory events -> per-metre rates ----------------------------------


@dataclass(frozen=True)
class EventSummary:
    """Collision, road-departure and stall statistics of one or more rollouts.

    Fields: ``metres`` travelled, ``collisions``, ``departures`` and ``stalls``
    counts, ``departure_durations`` (seconds, one per contiguous off-road run),
    ``steps`` and ``duration_s`` (total simulated time). Collision and departure
    rates are per metre (NaN when no distance was travelled, never a perfect 0);
    ``stall_rate`` is per metre with the metres floored at 1 m, so that a policy
    that stops on the spot gets a rate >= 1 per metre instead of 0/0, and
    ``stalls_per_minute`` is per minute of driving time.
    """

    metres: float
    collisions: int
    departures: int
    departure_durations: tuple[float, ...] = field(default=())
    steps: int = 0
    duration_s: float = 0.0
    stalls: int = 0

    @property
    def collision_rate(self) -> float:
        """Collisions per metre; NaN when no distance was travelled."""
        return self.collisions / self.metres if self.metres > 0 else math.nan

    @property
    def departure_rate(self) -> float:
        """Road departures per metre; NaN when no distance was travelled."""
        return self.departures / self.metres if self.metres > 0 else math.nan

    @property
    def stall_rate(self) -> float:
        """Stalls per metre, over max(metres, 1 m): finite and large for a policy that never moves."""
        return self.stalls / max(self.metres, 1.0)

    @property
    def stalls_per_minute(self) -> float:
        """Stalls per minute of driving; NaN for no steps."""
        return self.stalls / (self.duration_s / 60.0) if self.duration_s > 0 else math.nan

    @property
    def departure_duration_s(self) -> float:
        """Mean duration (s) of the off-road runs; NaN when there were none."""
        if not self.departure_durations:
            return math.nan
        return math.fsum(self.departure_durations) / len(self.departure_durations)


def _runs(mask: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) indices of the runs of True in ``mask``; a new rollout (``starts``) breaks runs."""
    first = mask & ~(np.concatenate(([False], mask[:-1])) & ~starts)
    last = mask & np.concatenate((~mask[1:] | starts[1:], [True]))
    return np.flatnonzero(first), np.flatnonzero(last)


def event_summary(
    distance_m: Any,
    collision_start: Any,
    off_road: Any,
    dt: float,
    *,
    rollout_start: Any = None,
    speed: Any = None,
    stall_speed: float = 0.5,
    stall_time_s: float = 5.0,
) -> EventSummary:
    """Collision/departure/stall counts, per-metre rates and departure durations.

    Inputs are per-step 1-D arrays of equal, non-zero length covering one or
    more rollouts laid end to end: ``distance_m`` (metres of each step, >= 0),
    ``collision_start`` (a new collision began), ``off_road`` (the car's centre
    was off the road during the step), optional ``rollout_start`` (the first
    step of each rollout, so that runs never join across rollouts; step 0
    always starts one) and optional ``speed`` (m/s; without it no stall is
    counted); ``dt`` is the step's duration (s, > 0).

    A departure is a contiguous run of off-road steps within a rollout (a run
    that begins at a rollout's first step counts); its duration is (steps in
    the run) × dt, so a run still going when the rollout ends counts only its
    observed steps. A stall is a run of steps with ``speed < stall_speed``
    lasting at least ``stall_time_s`` (ceil(stall_time_s / dt) steps; a run cut
    by the end of its rollout counts if it is already that long).
    collisions = number of ``collision_start`` steps, metres = Σ distance_m.
    """
    dist = _float_array("distance_m", distance_m, ndim=1)
    if np.any(dist < 0):
        raise DataError("distance_m: negative distances")
    n = dist.size
    flags = {}
    for name, x in (("collision_start", collision_start), ("off_road", off_road)):
        arr = _bool_array(name, x, ndim=1)
        if arr.size != n:
            raise DataError(f"{name}: length {arr.size} does not match distance_m's length {n}")
        flags[name] = arr
    starts = np.zeros(n, dtype=bool)
    if rollout_start is not None:
        starts = _bool_array("rollout_start", rollout_start, ndim=1).copy()
        if starts.size != n:
            raise DataError(f"rollout_start: length {starts.size} does not match distance_m's length {n}")
    starts[0] = True
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise DataError(f"dt: expected a positive scalar, got {dt!r}")
    dt_f = float(dt)
    if not math.isfinite(dt_f) or dt_f <= 0:
        raise DataError(f"dt: expected a finite step duration > 0 s, got {dt_f}")

    first, last = _runs(flags["off_road"], starts)
    durations = tuple(float(v) for v in (last - first + 1) * dt_f)
    stalls = 0
    if speed is not None:
        v = _float_array("speed", speed, ndim=1)
        if v.size != n:
            raise DataError(f"speed: length {v.size} does not match distance_m's length {n}")
        slow_first, slow_last = _runs(v < stall_speed, starts)
        stalls = int(np.count_nonzero(slow_last - slow_first + 1 >= max(1, math.ceil(stall_time_s / dt_f - 1e-9))))
    return EventSummary(
        metres=math.fsum(dist.tolist()),
        collisions=int(np.count_nonzero(flags["collision_start"])),
        departures=int(first.size),
        departure_durations=durations,
        steps=n,
        duration_s=n * dt_f,
        stalls=stalls,
    )


# -- aggregation over drives ---------------------------------------------


def mean_and_se(values: Any) -> tuple[float, float]:
    """Sample mean and standard error of the mean of 1-D ``values``: ``SE = s / sqrt(n)``, s the
    sample standard deviation (ddof=1); SE is 0 for a single value. (Statistics across training
    seeds are hgd.evaluation.stats'.)"""
    arr = _float_array("values", values, ndim=1)
    se = 0.0 if arr.size == 1 else float(arr.std(ddof=1)) / math.sqrt(arr.size)
    return float(arr.mean()), se
