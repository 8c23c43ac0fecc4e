"""Evaluation metrics for HG-DAgger novices (Kelly et al., ICRA 2019).

Pure numpy/scipy functions on plain arrays:

* Bhattacharyya coefficient/distance between two samples (e.g. steering
  angles of novice and expert), by histogram or Gaussian KDE.
* Binary classification scores from a confusion matrix, where the positive
  class is *occupied* (unsafe) and the negative class is *free*, and a fast
  sweep of those scores over doubt thresholds for the risk map.
* Per-metre collision and road-departure rates and departure durations from
  per-step rollout arrays, with pooling over rollouts.
* Mean, standard error and Student-t confidence intervals across seeds.

Every function refuses bad input (empty, mismatched, non-finite, wrongly
shaped or out-of-domain arrays) with :class:`hgd.errors.DataError`, whose
message names the argument at fault.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import integrate, stats

from hgd.errors import DataError

__all__ = [
    "SCORE_NAMES",
    "bhattacharyya_coefficient",
    "bhattacharyya_distance",
    "discrete_bhattacharyya_coefficient",
    "discrete_bhattacharyya_distance",
    "confusion",
    "classification_scores",
    "threshold_sweep",
    "best_threshold",
    "EventSummary",
    "event_summary",
    "pool_summaries",
    "mean_and_se",
    "confidence_interval",
]

#: Keys of the scores returned by :func:`classification_scores` and
#: :func:`threshold_sweep`.
SCORE_NAMES: tuple[str, ...] = (
    "micro_f1",
    "macro_f1",
    "balanced_accuracy",
    "free_f1",
    "occupied_f1",
)


# --------------------------------------------------------------------------
# Input validation helpers
# --------------------------------------------------------------------------


def _float_array(name: str, x: Any, *, ndim: int | None = None, allow_empty: bool = False) -> np.ndarray:
    """``x`` as a finite float64 array, or DataError naming ``name``."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name}: cannot be read as a float array ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise DataError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if not allow_empty and arr.size == 0:
        raise DataError(f"{name}: empty array")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name}: contains NaN or infinite values")
    return arr


def _bool_array(name: str, x: Any, *, ndim: int | None = None) -> np.ndarray:
    """``x`` as a bool array; accepts bool dtype or numbers that are all 0 or 1."""
    arr = np.asarray(x)
    if ndim is not None and arr.ndim != ndim:
        raise DataError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if arr.size == 0:
        raise DataError(f"{name}: empty array")
    if arr.dtype == np.bool_:
        return arr
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise DataError(f"{name}: expected a boolean array, got dtype {arr.dtype}")
    # Silently thresholding e.g. 0.7 or NaN would hide an upstream bug.
    if not np.all((arr == 0) | (arr == 1)):
        raise DataError(f"{name}: expected booleans (or 0/1 values only)")
    return arr.astype(bool)


# --------------------------------------------------------------------------
# Bhattacharyya distance
# --------------------------------------------------------------------------


def discrete_bhattacharyya_coefficient(p: Any, q: Any) -> float:
    """Bhattacharyya coefficient of two discrete distributions.

    ``p`` and ``q`` are 1-D non-negative weights over the same bins; each is
    normalised to sum to 1 first. Returns ``BC = sum_i sqrt(p_i q_i)`` in
    [0, 1] (1 for identical distributions, 0 for disjoint supports).
    """
    p_arr = _float_array("p", p, ndim=1)
    q_arr = _float_array("q", q, ndim=1)
    if p_arr.shape != q_arr.shape:
        raise DataError(f"q: length {q_arr.size} does not match p's length {p_arr.size}")
    for name, arr in (("p", p_arr), ("q", q_arr)):
        if np.any(arr < 0):
            raise DataError(f"{name}: negative weights")
        if arr.sum() <= 0:
            raise DataError(f"{name}: weights sum to zero")
    return _bc_from_weights(p_arr, q_arr)


def discrete_bhattacharyya_distance(p: Any, q: Any) -> float:
    """Bhattacharyya distance ``-ln(BC)`` of two discrete distributions.

    See :func:`discrete_bhattacharyya_coefficient`; ``inf`` when BC == 0.
    """
    return _distance_from_bc(discrete_bhattacharyya_coefficient(p, q))


def _bc_from_weights(p: np.ndarray, q: np.ndarray) -> float:
    bc = float(np.sum(np.sqrt((p / p.sum()) * (q / q.sum()))))
    # Rounding can push identical distributions a few ulps above 1.
    return min(max(bc, 0.0), 1.0)


def _distance_from_bc(bc: float) -> float:
    if bc <= 0.0:
        return math.inf
    return max(0.0, -math.log(bc))


def _hist_edges(a: np.ndarray, b: np.ndarray, bins: Any, range: tuple[float, float] | None) -> np.ndarray:
    """Common bin edges for the histogram estimator."""
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, (bool, np.bool_)):
        n_bins = int(bins)
        if n_bins < 1:
            raise DataError(f"bins: need at least 1 bin, got {n_bins}")
        if range is not None:
            lo, hi = _check_range(range)
        else:
            lo = float(min(a.min(), b.min()))
            hi = float(max(a.max(), b.max()))
            if lo == hi:
                # Same convention as np.histogram: widen a degenerate span.
                lo, hi = lo - 0.5, hi + 0.5
        return np.linspace(lo, hi, n_bins + 1)
    if range is not None:
        raise DataError("range: give either bin edges in bins or a range, not both")
    edges = _float_array("bins", bins, ndim=1)
    if edges.size < 2:
        raise DataError(f"bins: need at least 2 edges, got {edges.size}")
    if not np.all(np.diff(edges) > 0):
        raise DataError("bins: edges must be strictly increasing")
    return edges


def _check_range(range: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in range)
    except (TypeError, ValueError):
        raise DataError(f"range: expected a pair (low, high), got {range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
        raise DataError(f"range: need finite low < high, got ({lo}, {hi})")
    return lo, hi


def bhattacharyya_coefficient(
    a: Any,
    b: Any,
    *,
    bins: int | np.ndarray = 41,
    range: tuple[float, float] | None = None,
    method: str = "hist",
    grid_points: int = 2048,
    clip: bool = False,
) -> float:
    """Bhattacharyya coefficient ``BC`` in [0, 1] between the distributions of samples ``a`` and ``b``.

    ``a`` and ``b`` are 1-D finite samples (e.g. steering angles in rad),
    possibly of different sizes.

    ``method="hist"`` (histogram estimator):
        Both samples are binned on the same edges: ``bins`` if it is an array
        of strictly increasing edges; otherwise ``bins`` (an int) equal-width
        bins over ``range``, or over ``[min(a ∪ b), max(a ∪ b)]`` when
        ``range`` is None (widened by ±0.5 if that span is a single point).
        Bins are half-open ``[e_i, e_{i+1})`` except the last, which is
        closed (``np.histogram``). Samples outside the edges are dropped and
        each histogram is normalised over the samples inside, giving
        probabilities p, q; ``BC = Σ_i sqrt(p_i q_i)``. With ``clip=True``
        samples are first clipped into [first edge, last edge], so values
        beyond the range (e.g. steering saturated at the world's limit) count
        in the edge bins instead of being dropped.

    ``method="kde"`` (kernel estimator):
        Each sample gets a Gaussian KDE (``scipy.stats.gaussian_kde``, Scott's
        rule bandwidth ``n^(-1/5)·std``); the densities f, g are evaluated on
        ``grid_points`` equally spaced points and ``BC = ∫ sqrt(f g) dx`` is
        integrated with the trapezoid rule. The grid spans ``range`` if given
        (mass outside it is ignored, not renormalised), else the pooled sample
        span extended by 5 bandwidths of the wider kernel on each side. Needs
        at least 2 distinct values per sample. ``bins`` is not used (int
        ignored, edges refused); ``clip=True`` is refused.

    The result is clipped to [0, 1] against rounding.
    """
    a_arr = _float_array("a", a, ndim=1)
    b_arr = _float_array("b", b, ndim=1)
    if method == "hist":
        edges = _hist_edges(a_arr, b_arr, bins, range)
        if clip:
            a_arr, b_arr = np.clip(a_arr, edges[0], edges[-1]), np.clip(b_arr, edges[0], edges[-1])
        p, _ = np.histogram(a_arr, bins=edges)
        q, _ = np.histogram(b_arr, bins=edges)
        if p.sum() == 0:
            raise DataError("a: no sample falls inside the bin edges / range")
        if q.sum() == 0:
            raise DataError("b: no sample falls inside the bin edges / range")
        return _bc_from_weights(p.astype(np.float64), q.astype(np.float64))
    if method == "kde":
        if not isinstance(bins, (int, np.integer)):
            raise DataError("bins: bin edges only apply to method='hist'")
        if clip:
            raise DataError("clip: only applies to method='hist'")
        if not isinstance(grid_points, (int, np.integer)) or grid_points < 3:
            raise DataError(f"grid_points: need an int >= 3, got {grid_points!r}")
        kdes = []
        for name, arr in (("a", a_arr), ("b", b_arr)):
            if arr.size < 2 or np.ptp(arr) == 0:
                raise DataError(f"{name}: KDE needs at least 2 distinct values")
            kdes.append(stats.gaussian_kde(arr, bw_method="scott"))
        if range is not None:
            lo, hi = _check_range(range)
        else:
            pad = 5.0 * max(math.sqrt(float(k.covariance[0, 0])) for k in kdes)
            lo = float(min(a_arr.min(), b_arr.min())) - pad
            hi = float(max(a_arr.max(), b_arr.max())) + pad
        grid = np.linspace(lo, hi, int(grid_points))
        f, g = kdes[0](grid), kdes[1](grid)
        bc = float(integrate.trapezoid(np.sqrt(f * g), grid))
        return min(max(bc, 0.0), 1.0)
    raise DataError(f"method: expected 'hist' or 'kde', got {method!r}")


def bhattacharyya_distance(
    a: Any,
    b: Any,
    *,
    bins: int | np.ndarray = 41,
    range: tuple[float, float] | None = None,
    method: str = "hist",
    grid_points: int = 2048,
    clip: bool = False,
) -> float:
    """Bhattacharyya distance ``D_B = -ln(BC)`` between samples ``a`` and ``b``.

    ``BC`` is :func:`bhattacharyya_coefficient` with the same arguments (see
    there for the histogram and KDE estimators). ``D_B`` is 0 for identical
    estimated distributions, symmetric in (a, b), and ``inf`` when BC == 0
    (disjoint supports: no shared bin / underflowing KDE overlap).
    """
    return _distance_from_bc(
        bhattacharyya_coefficient(a, b, bins=bins, range=range, method=method, grid_points=grid_points, clip=clip)
    )


# --------------------------------------------------------------------------
# Binary classification: positive = occupied (unsafe), negative = free
# --------------------------------------------------------------------------


def confusion(y_true_occupied: Any, y_pred_occupied: Any) -> tuple[int, int, int, int]:
    """Confusion counts ``(tp, fp, fn, tn)`` with *occupied* as the positive class.

    ``y_true_occupied`` and ``y_pred_occupied`` are boolean arrays of the same
    (any) shape, True = occupied. tp: occupied predicted occupied; fp: free
    predicted occupied; fn: occupied predicted free; tn: free predicted free.
    """
    t = _bool_array("y_true_occupied", y_true_occupied)
    p = _bool_array("y_pred_occupied", y_pred_occupied)
    if t.shape != p.shape:
        raise DataError(f"y_pred_occupied: shape {p.shape} does not match y_true_occupied's shape {t.shape}")
    tp = int(np.count_nonzero(t & p))
    fp = int(np.count_nonzero(~t & p))
    fn = int(np.count_nonzero(t & ~p))
    tn = t.size - tp - fp - fn
    return tp, fp, fn, tn


def _safe_div(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, 0 where den == 0 (sklearn's zero_division=0)."""
    out = np.zeros(np.broadcast(num, den).shape, dtype=np.float64)
    np.divide(num, den, out=out, where=den > 0)
    return out


def classification_scores(tp: Any, fp: Any, fn: Any, tn: Any) -> dict[str, Any]:
    """Scores from confusion counts; occupied = positive class, free = negative.

    Arguments are non-negative finite counts (scalars or broadcastable arrays;
    non-integer weights such as pixel areas are accepted). With
    ``n = tp + fp + fn + tn`` (must be > 0 everywhere):

    * ``occupied_f1 = 2 tp / (2 tp + fp + fn)`` (F1 of the occupied class);
    * ``free_f1 = 2 tn / (2 tn + fn + fp)`` (F1 with free as the positive class);
    * ``macro_f1 = (occupied_f1 + free_f1) / 2`` — the paper's "Average F1";
    * ``micro_f1 = (tp + tn) / n`` — micro-averaged F1 over the two classes,
      which equals accuracy for single-label binary classification;
    * ``balanced_accuracy = (TPR + TNR) / 2`` with ``TPR = tp / (tp + fn)``,
      ``TNR = tn / (tn + fp)``.

    0/0 conventions: an F1 whose denominator is 0 (that class is neither
    present nor predicted) is 0, as sklearn's ``zero_division=0``. If one class
    has no true members its recall is undefined and ``balanced_accuracy`` is
    the recall of the other class alone (sklearn's ``balanced_accuracy_score``
    likewise drops the absent class).

    Returns a dict keyed by :data:`SCORE_NAMES`; values are floats for scalar
    inputs, float64 arrays of the broadcast shape otherwise.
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
    ground truth) are per-pixel arrays of the same shape; ``thresholds`` is a
    non-empty finite 1-D array, in any order. At threshold τ a pixel is
    predicted *free* (inside the estimated permitted set P̂ = {doubt ≤ τ})
    when ``doubt <= τ`` and *occupied* when ``doubt > τ``; comparisons are in
    float64.

    Cost is O(n log n + m log n) for n pixels and m thresholds: the doubt of
    occupied and of free pixels is sorted once, and per threshold the number
    of pixels with doubt ≤ τ in each class is a ``searchsorted``.

    Returns a dict with ``"thresholds"`` (float64 copy, input order), the
    int64 counts ``"tp"``, ``"fp"``, ``"fn"``, ``"tn"`` and the float64 scores
    of :func:`classification_scores` under :data:`SCORE_NAMES`, each of shape
    ``(m,)``.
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


def best_threshold(thresholds: Any, scores: Mapping[str, Any] | Any, key: str = "micro_f1") -> float:
    """The threshold with the highest score (the first one on ties).

    ``scores`` is either the dict from :func:`threshold_sweep` (``key`` picks
    the score) or a 1-D array of scores aligned with ``thresholds``.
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
    # np.argmax returns the first maximum.
    return float(thr[int(np.argmax(values))])


# --------------------------------------------------------------------------
# Trajectory events -> per-metre rates
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class EventSummary:
    """Collision and road-departure statistics of one or more rollouts.

    Fields: ``metres`` travelled, ``collisions`` and ``departures`` counts,
    ``departure_durations`` (seconds, one per contiguous off-road run),
    ``steps`` and ``duration_s`` (total simulated time). Rates are per metre;
    pooled summaries (:meth:`pool`, ``+``) sum counts, metres, steps and time
    and concatenate durations, so pooled rates are total events / total
    metres (not a mean of per-rollout rates).
    """

    metres: float
    collisions: int
    departures: int
    departure_durations: tuple[float, ...] = field(default=())
    steps: int = 0
    duration_s: float = 0.0

    @property
    def collision_rate(self) -> float:
        """Collisions per metre; NaN when no distance was travelled."""
        return self.collisions / self.metres if self.metres > 0 else math.nan

    @property
    def departure_rate(self) -> float:
        """Road departures per metre; NaN when no distance was travelled."""
        return self.departures / self.metres if self.metres > 0 else math.nan

    @property
    def departure_duration_s(self) -> float:
        """Mean duration (s) of the off-road runs; NaN when there were none."""
        if not self.departure_durations:
            return math.nan
        return math.fsum(self.departure_durations) / len(self.departure_durations)

    @property
    def off_road_s(self) -> float:
        """Total time (s) spent with the car's centre off the road."""
        return math.fsum(self.departure_durations)

    def __add__(self, other: EventSummary) -> EventSummary:
        if not isinstance(other, EventSummary):
            return NotImplemented
        return EventSummary(
            metres=self.metres + other.metres,
            collisions=self.collisions + other.collisions,
            departures=self.departures + other.departures,
            departure_durations=self.departure_durations + other.departure_durations,
            steps=self.steps + other.steps,
            duration_s=self.duration_s + other.duration_s,
        )

    @classmethod
    def pool(cls, summaries: Iterable[EventSummary]) -> EventSummary:
        """Pool summaries: counts, metres, steps and time summed, durations concatenated."""
        return pool_summaries(summaries)

    def as_dict(self) -> dict[str, float]:
        """Flat scalar dict (for logging): counts, metres, rates and mean duration."""
        return {
            "metres": float(self.metres),
            "steps": float(self.steps),
            "duration_s": float(self.duration_s),
            "collisions": float(self.collisions),
            "collision_rate": self.collision_rate,
            "departures": float(self.departures),
            "departure_rate": self.departure_rate,
            "departure_duration_s": self.departure_duration_s,
            "off_road_s": self.off_road_s,
        }


def pool_summaries(summaries: Iterable[EventSummary]) -> EventSummary:
    """Pool several :class:`EventSummary` into one (see :meth:`EventSummary.pool`)."""
    items = list(summaries)
    if not items:
        raise DataError("summaries: nothing to pool")
    for i, s in enumerate(items):
        if not isinstance(s, EventSummary):
            raise DataError(f"summaries: item {i} is a {type(s).__name__}, not an EventSummary")
    total = items[0]
    for s in items[1:]:
        total = total + s
    return total


def _run_starts(mask: np.ndarray, rollout_start: np.ndarray) -> np.ndarray:
    """True where a run of True in ``mask`` begins (a new rollout breaks runs)."""
    prev = np.concatenate(([False], mask[:-1])) & ~rollout_start
    return mask & ~prev


def event_summary(
    distance_m: Any,
    collision_start: Any,
    departure_start: Any,
    off_road: Any,
    dt: float,
    *,
    rollout_start: Any = None,
) -> EventSummary:
    """Collision/departure counts, per-metre rates and departure durations.

    Inputs are per-step 1-D arrays of equal, non-zero length covering one or
    more rollouts laid end to end:

    * ``distance_m``: metres travelled in each step (finite, ≥ 0);
    * ``collision_start``: a new collision began at this step;
    * ``departure_start``: the car's centre left the road at this step;
    * ``off_road``: the car's centre is off the road during this step;
    * ``dt``: step duration in seconds (finite scalar > 0);
    * ``rollout_start``: optional booleans marking the first step of each
      rollout, so that off-road runs never join across rollouts; None means
      one rollout. Step 0 always starts a rollout.

    A departure is a contiguous run of off-road steps within a rollout; its
    duration is (number of steps in the run) × dt, so a run still going when
    the rollout ends counts only its observed steps. ``departure_start`` must
    mark exactly the first step of each such run (it is checked against
    ``off_road``, and a mismatch raises DataError); departures = number of
    runs, collisions = number of ``collision_start`` steps, metres = Σ
    distance_m. ``departure_duration_s`` of the result is the mean run
    duration, NaN when there is no departure (``departure_durations`` is then
    empty); rates are NaN when metres == 0.
    """
    dist = _float_array("distance_m", distance_m, ndim=1)
    if np.any(dist < 0):
        raise DataError("distance_m: negative distances")
    n = dist.size
    flags = {}
    for name, x in (
        ("collision_start", collision_start),
        ("departure_start", departure_start),
        ("off_road", off_road),
    ):
        arr = _bool_array(name, x, ndim=1)
        if arr.size != n:
            raise DataError(f"{name}: length {arr.size} does not match distance_m's length {n}")
        flags[name] = arr
    if rollout_start is None:
        starts = np.zeros(n, dtype=bool)
    else:
        starts = _bool_array("rollout_start", rollout_start, ndim=1)
        if starts.size != n:
            raise DataError(f"rollout_start: length {starts.size} does not match distance_m's length {n}")
        starts = starts.copy()
    starts[0] = True
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise DataError(f"dt: expected a positive scalar, got {dt!r}")
    dt_f = float(dt)
    if not math.isfinite(dt_f) or dt_f <= 0:
        raise DataError(f"dt: expected a finite step duration > 0 s, got {dt_f}")

    off = flags["off_road"]
    dep = flags["departure_start"]
    run_start = _run_starts(off, starts)
    if not np.array_equal(dep, run_start):
        bad = int(np.flatnonzero(dep != run_start)[0])
        raise DataError(
            f"departure_start: step {bad} is {bool(dep[bad])} but off_road "
            f"{'starts' if run_start[bad] else 'does not start'} an off-road run there"
        )
    # A run's last step is off-road and followed by an on-road step, a new
    # rollout or the end of the data; starts and ends pair up in order.
    start_idx = np.flatnonzero(run_start)
    run_end_idx = np.flatnonzero(off & np.concatenate((~off[1:] | starts[1:], [True])))
    durations = tuple(float(v) for v in (run_end_idx - start_idx + 1) * dt_f)

    return EventSummary(
        metres=math.fsum(dist.tolist()),
        collisions=int(np.count_nonzero(flags["collision_start"])),
        departures=int(start_idx.size),
        departure_durations=durations,
        steps=n,
        duration_s=n * dt_f,
    )


# --------------------------------------------------------------------------
# Aggregation across seeds / layouts
# --------------------------------------------------------------------------


def _values(values: Any, axis: int) -> np.ndarray:
    arr = _float_array("values", values)
    if arr.ndim == 0:
        raise DataError("values: expected an array of values, got a scalar")
    if not -arr.ndim <= axis < arr.ndim:
        raise DataError(f"axis: {axis} out of range for values of shape {arr.shape}")
    return arr


def mean_and_se(values: Any, *, axis: int = 0) -> tuple[Any, Any]:
    """Sample mean and standard error of the mean along ``axis``.

    ``SE = s / sqrt(n)`` with ``s`` the sample standard deviation (ddof=1)
    and ``n`` the number of values along ``axis``; SE is defined as 0 when
    n == 1. Returns floats for 1-D ``values``, arrays otherwise (e.g. values
    of shape (seeds, iterations) give per-iteration curves).
    """
    arr = _values(values, axis)
    n = arr.shape[axis]
    mean = arr.mean(axis=axis)
    if n == 1:
        se = np.zeros_like(mean)
    else:
        se = arr.std(axis=axis, ddof=1) / math.sqrt(n)
    if arr.ndim == 1:
        return float(mean), float(se)
    return mean, se


def confidence_interval(values: Any, level: float = 0.95, *, axis: int = 0) -> tuple[Any, Any]:
    """Two-sided Student-t confidence interval for the mean along ``axis``.

    ``mean ± t_{(1+level)/2, n-1} · SE`` with SE from :func:`mean_and_se`.
    With a single value SE is 0 by convention and the interval collapses to
    (mean, mean) — it carries no uncertainty information then.
    ``level`` must lie strictly between 0 and 1.
    """
    if isinstance(level, (bool, np.bool_)) or not isinstance(level, (int, float, np.integer, np.floating)):
        raise DataError(f"level: expected a number in (0, 1), got {level!r}")
    if not 0.0 < float(level) < 1.0:
        raise DataError(f"level: expected a number in (0, 1), got {level}")
    arr = _values(values, axis)
    n = arr.shape[axis]
    mean, se = mean_and_se(arr, axis=axis)
    half = se * float(stats.t.ppf(0.5 + float(level) / 2.0, n - 1)) if n > 1 else se * 0.0
    return mean - half, mean + half
