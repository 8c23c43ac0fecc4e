"""Tests of hgd.evaluation.metrics against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hgd.errors import DataError
from hgd.evaluation import (
    SCORE_NAMES,
    bhattacharyya_coefficient,
    bhattacharyya_distance,
    classification_scores,
    event_summary,
    mean_and_se,
    optimum,
    threshold_sweep,
)

# --------------------------------------------------------------------------
# Bhattacharyya
# --------------------------------------------------------------------------


def test_identical_samples_distance_zero_hist():
    a = np.random.default_rng(0).normal(0.0, 0.2, size=500)
    assert bhattacharyya_distance(a, a.copy()) == 0.0
    assert bhattacharyya_coefficient(a, a) == 1.0


def test_single_point_samples_identical():
    # Degenerate span: all mass in one (widened) bin for both -> BC = 1.
    assert bhattacharyya_distance([0.3, 0.3], [0.3]) == 0.0


def test_disjoint_samples_infinite():
    assert bhattacharyya_distance([0.0, 0.1, 0.2], [5.0, 5.1]) == math.inf
    assert bhattacharyya_coefficient([0.0, 0.1, 0.2], [5.0, 5.1]) == 0.0


def test_hand_computed_histogram():
    # bins [0,1), [1,2), [2,3]: a -> p = [0.5, 0.5, 0], b -> q = [0, 0.5, 0.5]
    # BC = sqrt(.5*0) + sqrt(.5*.5) + sqrt(0*.5) = 0.5, D = -ln 0.5 = ln 2.
    a, b = [0.5, 1.5], [1.5, 2.5]
    assert bhattacharyya_coefficient(a, b, bins=3, range=(0.0, 3.0)) == pytest.approx(0.5)
    assert bhattacharyya_distance(a, b, bins=3, range=(0.0, 3.0)) == pytest.approx(math.log(2))


def test_hand_computed_unequal_weights():
    # p = [1/4, 3/4], q = [3/4, 1/4]: BC = 2 * sqrt(3/16) = sqrt(3)/2 ≈ 0.8660, D = -ln(sqrt(3)/2) ≈ 0.1438.
    # Samples: a has 1 in [0,1), 3 in [1,2]; b the reverse; span [0.5, 1.5] -> 2 equal bins.
    a = [0.5, 1.5, 1.5, 1.5]
    b = [0.5, 0.5, 0.5, 1.5]
    assert bhattacharyya_distance(a, b, bins=2) == pytest.approx(-math.log(math.sqrt(3) / 2))


def test_range_drops_outside_samples():
    # 9.0 lies outside range (0, 2): a -> p = [1/2, 1/2]; b -> q = [1/2, 1/2]; BC = 1.
    assert bhattacharyya_distance([0.5, 1.5, 9.0], [0.5, 1.5], bins=2, range=(0, 2)) == 0.0


def test_clip_counts_saturated_samples_in_the_edge_bins():
    # half of a saturates at +0.5, beyond the range +-0.4: dropped by default, last bin with clip
    rng = np.random.default_rng(0)
    inner = rng.uniform(-0.3, 0.3, 500)
    a = np.concatenate([inner, np.full(500, 0.5)])
    edge = np.concatenate([inner, np.full(500, 0.4)])  # the same, saturated exactly at the last edge
    span = (-0.4, 0.4)
    assert bhattacharyya_coefficient(a, inner, bins=8, range=span) == pytest.approx(1.0)
    clipped = bhattacharyya_coefficient(a, inner, bins=8, range=span, clip=True)
    assert clipped == pytest.approx(math.sqrt(0.5))  # half of a's mass sits in the last bin, none of inner's
    assert bhattacharyya_coefficient(a, edge, bins=8, range=span, clip=True) == pytest.approx(1.0)
    assert bhattacharyya_distance(a, inner, bins=8, range=span, clip=True) == pytest.approx(-math.log(clipped))
    # b far below the range: the first bin takes it
    assert bhattacharyya_coefficient([0.2], [-9.0], bins=2, range=(0.0, 1.0), clip=True) == 1.0


def test_symmetric():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 1, 300), rng.normal(0.5, 1.3, 200)
    assert bhattacharyya_distance(a, b) == pytest.approx(bhattacharyya_distance(b, a), rel=1e-12)


def test_two_normals_close_to_closed_form():
    # Equal σ: D_B = (μ1 - μ2)^2 / (8 σ^2) = 1/8
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 5000), rng.normal(1, 1, 5000)
    assert bhattacharyya_distance(a, b, bins=41) == pytest.approx(0.125, abs=0.03)


# --------------------------------------------------------------------------
# Classification scores
# --------------------------------------------------------------------------


def test_scores_known_matrix():
    s = classification_scores(tp=6, fp=2, fn=3, tn=9)
    # n = 20; occupied F1 = 2*6 / (2*6 + 2 + 3) = 12/17
    assert s["occupied_f1"] == pytest.approx(12 / 17)
    # free F1 = 2*9 / (2*9 + 3 + 2) = 18/23
    assert s["free_f1"] == pytest.approx(18 / 23)
    assert s["macro_f1"] == pytest.approx((12 / 17 + 18 / 23) / 2)
    # micro F1 = accuracy = (6 + 9) / 20
    assert s["micro_f1"] == pytest.approx(0.75)
    # TPR = 6/9, TNR = 9/11
    assert s["balanced_accuracy"] == pytest.approx((6 / 9 + 9 / 11) / 2)
    assert set(s) == set(SCORE_NAMES)
    assert all(isinstance(v, float) for v in s.values())


def test_scores_no_occupied_at_all():
    # No occupied pixel, none predicted: occupied F1 = 0/0 -> 0; free F1 = 10/10 = 1;
    # balanced accuracy = TNR alone = 5/5 = 1.
    s = classification_scores(0, 0, 0, 5)
    assert s["occupied_f1"] == 0.0
    assert s["free_f1"] == 1.0
    assert s["macro_f1"] == 0.5
    assert s["micro_f1"] == 1.0
    assert s["balanced_accuracy"] == 1.0


def test_scores_everything_predicted_free():
    # tp=0, fp=0, fn=4, tn=6: occupied F1 = 0/4 = 0; free F1 = 12/(12+4) = 0.75;
    # accuracy = 6/10; TPR = 0, TNR = 1 -> balanced 0.5.
    s = classification_scores(0, 0, 4, 6)
    assert s["occupied_f1"] == 0.0
    assert s["free_f1"] == pytest.approx(0.75)
    assert s["macro_f1"] == pytest.approx(0.375)
    assert s["micro_f1"] == pytest.approx(0.6)
    assert s["balanced_accuracy"] == pytest.approx(0.5)


def test_scores_everything_predicted_occupied_no_occupied_truth():
    # tp=0, fp=3, fn=0, tn=0: both F1 = 0; accuracy 0; TNR = 0 (only class present).
    s = classification_scores(0, 3, 0, 0)
    assert all(s[k] == 0.0 for k in SCORE_NAMES)


def test_scores_vectorised_matches_scalar():
    tp, fp, fn, tn = np.array([6, 0, 0]), np.array([2, 0, 0]), np.array([3, 0, 4]), np.array([9, 5, 6])
    v = classification_scores(tp, fp, fn, tn)
    for i in range(3):
        s = classification_scores(int(tp[i]), int(fp[i]), int(fn[i]), int(tn[i]))
        for k in SCORE_NAMES:
            assert v[k][i] == pytest.approx(s[k])


# --------------------------------------------------------------------------
# Threshold sweep
# --------------------------------------------------------------------------


def _naive_sweep(doubt, occupied, thresholds):
    out = {k: [] for k in (*SCORE_NAMES, "tp", "fp", "fn", "tn")}
    for tau in thresholds:
        pred_occ = doubt > tau  # outside P̂ = {doubt <= τ}
        tp, fp = int(np.sum(occupied & pred_occ)), int(np.sum(~occupied & pred_occ))
        fn, tn = int(np.sum(occupied & ~pred_occ)), int(np.sum(~occupied & ~pred_occ))
        s = classification_scores(tp, fp, fn, tn)
        for k, v in zip(("tp", "fp", "fn", "tn"), (tp, fp, fn, tn)):
            out[k].append(v)
        for k in SCORE_NAMES:
            out[k].append(s[k])
    return {k: np.array(v) for k, v in out.items()}


def _check_against_naive(doubt, occupied, thresholds):
    fast = threshold_sweep(doubt, occupied, thresholds)
    slow = _naive_sweep(doubt, occupied, thresholds)
    np.testing.assert_array_equal(fast["thresholds"], np.asarray(thresholds, dtype=float))
    for k in ("tp", "fp", "fn", "tn"):
        np.testing.assert_array_equal(fast[k], slow[k], err_msg=k)
    for k in SCORE_NAMES:
        np.testing.assert_allclose(fast[k], slow[k], rtol=1e-12, atol=0, err_msg=k)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sweep_matches_naive_fixed_seeds(seed):
    rng = np.random.default_rng(seed)
    # Integer doubts give many ties with the thresholds (τ == doubt -> predicted free).
    doubt = rng.integers(0, 10, size=(30, 40)).astype(float)
    occupied = rng.random((30, 40)) < 0.3
    thresholds = np.array([-5.0, 0.0, 3.0, 3.5, 9.0, 20.0, 1.0])  # unsorted, below min, above max
    _check_against_naive(doubt, occupied, thresholds)
    fast = threshold_sweep(doubt, occupied, thresholds)
    # τ below every doubt: all predicted occupied -> no fn/tn; above: all free.
    assert fast["fn"][0] == 0 and fast["tn"][0] == 0
    assert fast["tp"][5] == 0 and fast["fp"][5] == 0


@settings(max_examples=60, deadline=None)
@given(
    doubt=hnp.arrays(np.float64, st.integers(1, 50), elements=st.floats(-3, 3, allow_nan=False)),
    occ_seed=st.integers(0, 2**32 - 1),
    thresholds=hnp.arrays(np.float64, st.integers(1, 8), elements=st.floats(-4, 4, allow_nan=False)),
)
def test_sweep_matches_naive_hypothesis(doubt, occ_seed, thresholds):
    occupied = np.random.default_rng(occ_seed).random(doubt.shape) < 0.5
    # Add thresholds equal to some doubts to exercise ties.
    thresholds = np.concatenate([thresholds, doubt[:2]])
    _check_against_naive(doubt, occupied, thresholds)


def test_sweep_hand_case():
    doubt = np.array([0.1, 0.2, 0.3, 0.4])
    occupied = np.array([False, False, True, True])
    out = threshold_sweep(doubt, occupied, [0.2])
    # τ = 0.2: predicted free = {0.1, 0.2} which are exactly the free pixels -> perfect.
    assert (out["tp"][0], out["fp"][0], out["fn"][0], out["tn"][0]) == (2, 0, 0, 2)
    assert all(out[k][0] == 1.0 for k in SCORE_NAMES)


def test_sweep_large_runs():
    rng = np.random.default_rng(5)
    doubt = rng.random(1_000_000)
    occupied = rng.random(1_000_000) < doubt  # doubt correlated with occupancy
    out = threshold_sweep(doubt, occupied, np.linspace(0, 1, 100))
    assert out["micro_f1"].shape == (100,)
    assert 0.3 < optimum(np.linspace(0, 1, 100), out, key="micro_f1")["threshold"] < 0.7


def test_optimum_first_on_ties_and_edge_flag():
    thr = np.array([0.1, 0.2, 0.3, 0.4])
    assert optimum(thr, np.array([0.5, 0.9, 0.9, 0.1])) == {"threshold": 0.2, "score": 0.9, "at_edge": False}
    assert optimum(thr, {"macro_f1": [0.0, 0.0, 0.0, 1.0]}, key="macro_f1") == {
        "threshold": 0.4, "score": 1.0, "at_edge": True}
    # a plateau starting at the first threshold: the first best is the edge
    assert optimum(thr, [0.7, 0.7, 0.2, 0.1])["at_edge"]


def test_balanced_accuracy_and_macro_f1_pick_other_thresholds_than_micro_f1():
    # 1 occupied pixel (doubt 0.9) among 10 free ones (doubts 0.1 .. 0.8, 0.95, 0.97); n = 11.
    # tau = 0.05: all occupied: tp=1 fp=10 fn=0 tn=0  -> micro 1/11, balanced (1 + 0)/2,
    #             occupied F1 2/12, free F1 0
    # tau = 0.85: tp=1 fp=2 fn=0 tn=8                 -> micro 9/11, balanced (1 + 8/10)/2 = 0.9,
    #             occupied F1 2/4, free F1 16/18
    # tau = 0.99: all free: tp=0 fp=0 fn=1 tn=10      -> micro 10/11, balanced (0 + 1)/2,
    #             occupied F1 0, free F1 20/21
    doubt = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.95, 0.97, 0.9])
    occupied = np.arange(11) == 10
    out = threshold_sweep(doubt, occupied, [0.05, 0.85, 0.99])
    np.testing.assert_allclose(out["micro_f1"], [1 / 11, 9 / 11, 10 / 11])
    np.testing.assert_allclose(out["balanced_accuracy"], [0.5, 0.9, 0.5])
    np.testing.assert_allclose(out["macro_f1"], [(2 / 12) / 2, (2 / 4 + 16 / 18) / 2, (20 / 21) / 2])
    # micro F1 (accuracy) prefers calling everything free, an optimum on the grid's edge;
    # balanced accuracy and macro F1 want the occupied pixel found
    assert optimum(out["thresholds"], out, key="micro_f1") == {"threshold": 0.99, "score": 10 / 11, "at_edge": True}
    assert optimum(out["thresholds"], out, key="balanced_accuracy") == {
        "threshold": 0.85, "score": pytest.approx(0.9), "at_edge": False}
    assert optimum(out["thresholds"], out, key="macro_f1")["threshold"] == 0.85


# --------------------------------------------------------------------------
# Events
# --------------------------------------------------------------------------


def _hand_trajectory():
    n = 10
    distance = np.full(n, 0.5)  # 10 * 0.5 m = 5 m
    collision = np.zeros(n, bool)
    collision[2] = True
    off = np.zeros(n, bool)
    off[[4, 5, 6, 8]] = True  # runs 4–6 (3 steps) and 8–8 (1 step)
    return distance, collision, off


def test_event_summary_hand_case():
    s = event_summary(*_hand_trajectory(), dt=0.1)
    assert s.metres == pytest.approx(5.0)
    assert s.collisions == 1
    assert s.collision_rate == pytest.approx(1 / 5)
    assert s.departures == 2
    assert s.departure_rate == pytest.approx(2 / 5)
    # durations 3 * 0.1 = 0.3 s and 1 * 0.1 = 0.1 s; mean 0.2 s
    assert s.departure_durations == pytest.approx((0.3, 0.1))
    assert s.departure_duration_s == pytest.approx(0.2)
    assert s.steps == 10 and s.duration_s == pytest.approx(1.0)
    assert s.stalls == 0 and s.stall_rate == 0.0  # no speeds given: no stall counted


def test_event_summary_no_departures_nan():
    s = event_summary([1.0, 1.0], [False, False], [False, False], dt=0.1)
    assert s.departures == 0 and s.departure_durations == ()
    assert math.isnan(s.departure_duration_s)
    assert s.departure_rate == 0.0


def test_event_summary_zero_metres_rate_nan():
    s = event_summary([0.0], [True], [False], dt=0.1)
    assert math.isnan(s.collision_rate) and math.isnan(s.departure_rate)


def test_event_summary_off_road_at_end_and_rollout_boundary():
    # Two rollouts of 3 steps: off-road in steps 1–2 (end of rollout 1, censored at 2 steps)
    # and 3–3 (start of rollout 2): two runs, not one run of 3.
    off = np.array([0, 1, 1, 1, 0, 0], bool)
    starts = np.array([1, 0, 0, 1, 0, 0], bool)
    s = event_summary(np.ones(6), np.zeros(6, bool), off, dt=0.5, rollout_start=starts)
    assert s.departures == 2
    assert s.departure_durations == pytest.approx((1.0, 0.5))
    # without the boundary it is one run of 3 steps
    one = event_summary(np.ones(6), np.zeros(6, bool), off, dt=0.5)
    assert one.departures == 1 and one.departure_durations == pytest.approx((1.5,))


def test_stalls_by_hand():
    # dt = 1 s, a stall = speed < 0.5 m/s for >= 3 s. Two rollouts, steps 0-6 and 7-15:
    #   4 0.4 0.3 0.2 4 0.1 0.1 | 0.1 0.2 4 0 0 0 0 4 4
    # runs below 0.5: [1-3] 3 s: a stall; [5-6] 2 s, cut by its rollout's end: none; [7-8] 2 s:
    # none; [10-13] 4 s: a stall -> 2. As one rollout [5-8] is 4 s: a third stall.
    speed = np.array([4, 0.4, 0.3, 0.2, 4, 0.1, 0.1, 0.1, 0.2, 4, 0, 0, 0, 0, 4, 4])
    starts = np.zeros(16, bool)
    starts[[0, 7]] = True
    flags = np.zeros(16, bool)
    s = event_summary(speed * 1.0, flags, flags, dt=1.0, rollout_start=starts, speed=speed, stall_time_s=3.0)
    assert s.stalls == 2
    metres = float(speed.sum())
    assert s.stall_rate == pytest.approx(2 / metres) and s.stalls_per_minute == pytest.approx(2 / (16 / 60))
    assert event_summary(speed * 1.0, flags, flags, dt=1.0, speed=speed, stall_time_s=3.0).stalls == 3
    # a policy that never moves: 0/0 metres gives no perfect score -- collision and departure
    # rates are undefined (NaN) and the stall rate is floored at 1 m: one stall per metre
    still = event_summary(np.zeros(60), np.zeros(60, bool), np.zeros(60, bool), dt=0.1, speed=np.zeros(60))
    assert still.stalls == 1 and still.stall_rate == 1.0 and math.isnan(still.collision_rate)
    assert still.stalls_per_minute == pytest.approx(10.0)


# --------------------------------------------------------------------------
# Aggregation
# --------------------------------------------------------------------------


def test_mean_and_se_hand():
    # values 1, 2, 3, 4: mean 2.5; s^2 = (2.25+0.25+0.25+2.25)/3 = 5/3; SE = sqrt(5/3)/2
    m, se = mean_and_se([1.0, 2.0, 3.0, 4.0])
    assert m == pytest.approx(2.5)
    assert se == pytest.approx(math.sqrt(5 / 3) / 2)
    assert mean_and_se([7.0]) == (7.0, 0.0)


# --------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------

_GOOD = _hand_trajectory()


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: bhattacharyya_distance([], [1.0]), "a"),
        (lambda: bhattacharyya_distance([1.0], [np.nan]), "b"),
        (lambda: bhattacharyya_distance([[1.0]], [1.0]), "a"),
        (lambda: bhattacharyya_distance([1.0], [1.0], bins=0), "bins"),
        (lambda: bhattacharyya_distance([1.0], [1.0], bins=np.array([0.0, 0.0, 1.0])), "bins"),
        (lambda: bhattacharyya_distance([1.0], [1.0], range=(1.0, 0.0)), "range"),
        (lambda: bhattacharyya_distance([5.0], [1.0], bins=2, range=(0, 2)), "a"),
        (lambda: classification_scores(-1, 0, 0, 1), "tp"),
        (lambda: classification_scores(1, np.nan, 0, 1), "fp"),
        (lambda: classification_scores(0, 0, 0, 0), "total"),
        (lambda: threshold_sweep([0.1, 0.2], [True], [0.1]), "occupied"),
        (lambda: threshold_sweep([0.1, np.nan], [True, False], [0.1]), "doubt"),
        (lambda: threshold_sweep([0.1, 0.2], [True, False], [[0.1]]), "thresholds"),
        (lambda: threshold_sweep([0.1, 0.2], [True, False], []), "thresholds"),
        (lambda: optimum([0.1, 0.2], [1.0]), "scores"),
        (lambda: optimum([0.1], {"micro_f1": [1.0]}, key="nope"), "key"),
        (lambda: event_summary(-_GOOD[0], *_GOOD[1:], dt=0.1), "distance_m"),
        (lambda: event_summary(_GOOD[0][:5], *_GOOD[1:], dt=0.1), "collision_start"),
        (lambda: event_summary(*_GOOD[:2], _GOOD[2][:-1], dt=0.1), "off_road"),
        (lambda: event_summary(*_GOOD, dt=0.0), "dt"),
        (lambda: event_summary(*_GOOD, dt=np.array([0.1])), "dt"),
        (lambda: event_summary([], [], [], dt=0.1), "distance_m"),
        (lambda: event_summary(*_GOOD, dt=0.1, rollout_start=[True]), "rollout_start"),
        (lambda: event_summary(*_GOOD, dt=0.1, speed=[1.0]), "speed"),
        (lambda: mean_and_se([]), "values"),
        (lambda: mean_and_se([1.0, np.nan]), "values"),
        (lambda: mean_and_se([[1.0, 2.0]]), "values"),
    ],
)
def test_bad_input_raises_data_error_naming_argument(call, name):
    with pytest.raises(DataError, match=name):
        call()
