"""Tests of hgd.evaluation.stats and hgd.evaluation.claims against hand-computed cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hgd.errors import DataError
from hgd.evaluation.claims import (
    CLAIMS,
    DECISION_RULE,
    claims,
    curve_window_means,
    summary_text,
)
from hgd.evaluation.stats import paired_verdict, ratio_summary, seed_summary
from hgd.evaluation.verdicts import SEEDS_CAP, seeds_needed

T975_DF1 = 12.706204736174707  # scipy.stats.t.ppf(0.975, 1)
T975_DF2 = 4.302652729911275  # scipy.stats.t.ppf(0.975, 2)

# --------------------------------------------------------------------------
# seed_summary
# --------------------------------------------------------------------------


def test_t_interval_by_hand():
    s = seed_summary([1, 2, 3], nonnegative=False)
    half = T975_DF2 * 1.0 / math.sqrt(3)  # s = 1, SE = 1/sqrt(3): half-width 2.4841
    assert s["mean"] == pytest.approx(2.0)
    assert s["ci"] == pytest.approx([2 - half, 2 + half])
    assert s["ci"][0] == pytest.approx(-0.48414, abs=1e-5)
    assert s["n"] == 3 and s["per_seed"] == [1.0, 2.0, 3.0]


def test_nonnegative_interval_clipped_at_zero():
    s = seed_summary([1, 2, 3], nonnegative=True)
    assert s["ci"][0] == 0.0
    assert s["ci"][1] == pytest.approx(2 + T975_DF2 / math.sqrt(3))
    with pytest.raises(DataError, match="negative"):
        seed_summary([1, -2, 3], nonnegative=True)


def test_single_value_has_no_interval():
    s = seed_summary([0.5], nonnegative=True)
    assert s == {"mean": 0.5, "ci": None, "per_seed": [0.5], "n": 1}


def test_nan_and_none_kept_per_seed_but_left_out():
    s = seed_summary([1, None, float("nan"), 3], nonnegative=False)
    assert s["per_seed"] == [1.0, None, None, 3.0]
    assert s["n"] == 2 and s["mean"] == pytest.approx(2.0)
    # s = sqrt(2), SE = 1, df = 1.
    assert s["ci"] == pytest.approx([2 - T975_DF1, 2 + T975_DF1])
    none = seed_summary([None, float("nan")], nonnegative=True)
    assert none["mean"] is None and none["ci"] is None and none["n"] == 0


@pytest.mark.parametrize("bad", [[], "123", 3.0, [1, "x"], [True, 1]])
def test_bad_values_refused(bad):
    with pytest.raises(DataError):
        seed_summary(bad, nonnegative=False)


# --------------------------------------------------------------------------
# paired_verdict and ratio_summary
# --------------------------------------------------------------------------


def test_paired_verdict_sides():
    a, b = [1, 2, 3], [3, 4, 5.5]  # d = [-2, -2, -2.5]: mean -13/6, SE = 1/6
    v = paired_verdict(a, b, "less")
    half = T975_DF2 * (1 / 6)
    assert v["diff"]["ci"] == pytest.approx([-13 / 6 - half, -13 / 6 + half])
    assert v["holds"] is True
    assert paired_verdict(a, b, "greater")["holds"] is False
    assert paired_verdict(b, a, "greater")["holds"] is True
    # d = [-1, 1, 0]: the interval straddles 0.
    assert paired_verdict([1, 3, 2], [2, 2, 2], "less")["holds"] is None


def test_all_zero_differences_strict_vs_non_strict():
    zeros = [0.0, 0.0, 0.0]
    for side in ("less", "greater"):
        strict = paired_verdict(zeros, zeros, side, strict=True)
        assert strict["diff"]["ci"] == [0.0, 0.0]
        assert strict["holds"] is False  # "a < b" with no difference at all: fails
        assert paired_verdict(zeros, zeros, side, strict=False)["holds"] is True  # "a <= b": holds


def test_paired_verdict_n1_nan_and_errors():
    assert paired_verdict([1.0], [2.0], "less")["holds"] is None
    v = paired_verdict([1.0, None, 2.0, 3.0], [3.0, 0.0, float("nan"), 4.0], "less")
    assert v["diff"]["per_seed"] == [-2.0, None, None, -1.0] and v["diff"]["n"] == 2
    with pytest.raises(DataError):
        paired_verdict([1, 2], [1, 2, 3], "less")
    with pytest.raises(DataError):
        paired_verdict([1, 2], [1, 2], "lower")
    with pytest.raises(DataError):
        paired_verdict([], [], "less")


def test_ratio_summary_infinite_and_undefined():
    r = ratio_summary([2.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    assert r["per_seed"] == [2.0, math.inf, None]
    assert r["n"] == 1 and r["n_inf"] == 1 and r["mean"] == 2.0 and r["ci"] is None
    assert r["pooled"] == pytest.approx(1.0 / (1.0 / 3.0))
    assert ratio_summary([1.0, 2.0], [0.0, 0.0])["pooled"] == math.inf
    assert ratio_summary([0.0, 0.0], [0.0, 0.0])["pooled"] is None


# --------------------------------------------------------------------------
# R1's curve summary
# --------------------------------------------------------------------------


def _pts(pairs):
    return [{"labels": x, "collision_rate": y, "departure_rate": y} for x, y in pairs]


def test_curve_window_means_by_hand():
    a = _pts([(10_000, 1.0), (12_000, 2.0), (16_000, 4.0)])
    # Two points at 15,000 labels are averaged (3.0); a NaN point is dropped.
    b = _pts([(10_000, 0.0), (14_000, 2.0), (15_000, 2.0), (15_000, 4.0), (13_000, float("nan"))])
    means, windows = curve_window_means({"a": [a], "b": [b]}, "collision_rate")
    assert windows == [[10_000.0, 15_000.0]]  # the range both cover: no extrapolation past b's end
    # a: 1 -> 2 over 2k (area 3000), 2 -> 3.5 over 3k (8250); over the 5k width
    assert means["a"] == pytest.approx([(3000 + 8250) / 5000])
    assert means["b"] == pytest.approx([(4000 + 2500) / 5000])  # 0 -> 2 over 4k, 2 -> 3 over 1k
    # with the optional floor at 12,000 labels (the paper's "from 12,000 on")
    means, windows = curve_window_means({"a": [a], "b": [b]}, "collision_rate", from_labels=12_000)
    assert windows == [[12_000.0, 15_000.0]]
    assert means["a"] == pytest.approx([2.75])  # line from 2 to 3.5
    assert means["b"] == pytest.approx([(3000 + 2500) / 3000])  # 1 -> 2 over 2k, 2 -> 3 over 1k


def test_curve_window_empty_or_single_point():
    short = _pts([(10_000, 1.0), (11_000, 2.0)])
    means, windows = curve_window_means({"a": [short], "b": [short]}, "departure_rate", from_labels=12_000)
    assert windows == [None] and math.isnan(means["a"][0])
    later = _pts([(12_000, 1.0), (13_000, 2.0)])  # curves that do not overlap have no common range
    means, windows = curve_window_means({"a": [short], "b": [later]}, "departure_rate")
    assert windows == [None] and math.isnan(means["b"][0])
    means, windows = curve_window_means({"a": [_pts([(10_000, 1.0), (14_000, 3.0)])]}, "collision_rate",
                                        from_labels=14_000)
    assert windows == [[14_000.0, 14_000.0]] and means["a"] == [3.0]


# --------------------------------------------------------------------------
# Synthetic results: hold, fail, undecided
# --------------------------------------------------------------------------

SEEDS = [1, 2, 3, 4, 5]
NOISE = [0.0, 1.0, -1.0, 2.0, -2.0]  # per seed
SWING = [1.0, -1.0, 2.0, -2.0, 0.5]  # per seed, mean 0.1: a difference that straddles 0


def _curve(level, s, last):
    labels = [10_000, 12_000, 14_000, 16_000, 18_000, last]
    return [{"labels": x, "collision_rate": level + 1e-5 * NOISE[s], "departure_rate": 2 * level} for x in labels]


def _results(kind):
    """Synthetic per-seed results where every claim holds ("hold"), fails ("fail") or is undecided."""
    hg = {"hold": 1e-3, "fail": 9e-3}.get(kind)
    methods = {}
    for m, level, bh, events, sign in (("bc", 4e-3, 0.12, 3, 1), ("dagger", 3e-3, 0.10, 2, -1),
                                       ("hgdagger", hg, 0.08, 0, 1)):
        curves, finals, bhatt = [], [], []
        for s in range(len(SEEDS)):
            lv = level if level is not None else 3e-3 + 1e-3 * SWING[s]  # undecided: HG ~ DAgger
            curves.append(_curve(lv, s, 19_000 if m == "hgdagger" else 20_000))
            if kind == "fail" and m == "hgdagger":
                e = 2 + s % 2
            elif kind == "undecided" and m == "hgdagger":
                e = 1 if s == 0 else 0
            else:
                e = events
            finals.append({"collisions": e, "departures": e // 2, "collision_rate": e * 1e-3,
                           "departure_rate": (e // 2) * 1e-3, "stalls": 0, "metres": 1000.0})
            b = {"hold": bh, "fail": 0.2 - bh}.get(kind, 0.1 + 0.01 * sign * SWING[s])
            bhatt.append(b + 1e-4 * NOISE[s])
        methods[m] = {"curve": curves, "final": finals, "bhattacharyya": bhatt}
    risk = []
    for s in range(len(SEEDS)):
        inside = {"collision_rate": 0.6e-3, "departure_rate": 0.6e-3, "departure_duration_s": 1.6}
        scale = {"hold": 12.0 + NOISE[s], "fail": 0.5 + 0.01 * NOISE[s]}.get(kind, 1.0 + 0.5 * SWING[s])
        outside = {k: v * scale for k, v in inside.items()}
        factor = {"hold": 1.2, "fail": 8.0}.get(kind, 2.0 ** (1.0 + 0.5 * SWING[s]))
        risk.append({"tau": 0.25 * factor, "safety": {"inside": inside, "outside": outside},
                     "classification": {"best_threshold_balanced_accuracy": 0.25, "on_edge": False}})
    return {"seeds": list(SEEDS), "methods": methods, "risk": risk}


@pytest.mark.parametrize("kind, expected", [("hold", True), ("fail", False), ("undecided", None)])
def test_every_claim_verdict(kind, expected):
    out = claims(_results(kind))
    assert set(out) == set(CLAIMS)
    for key in CLAIMS:
        c = out[key]
        assert c["holds"] is expected, (key, c["sentence"])
        assert c["verdict"] == {True: "holds", False: "fails", None: "undecided"}[expected]
        assert ("seeds_needed" in c) is (expected is None)
        assert c["statement"] and c["sentence"].endswith(".") and "\n" not in c["sentence"]
    json.dumps(out, allow_nan=False)  # plain JSON: NaN never leaks out


def test_hold_numbers_and_sentences():
    out = claims(_results("hold"))
    r1 = out["R1"]["numbers"]["collision_rate"]
    assert r1["windows"] == [[10_000.0, 19_000.0]] * 5  # HG-DAgger's curve ends first
    assert r1["hgdagger-dagger"]["diff"]["mean"] == pytest.approx(-2e-3)
    assert out["R2"]["numbers"]["collision_rate"]["ratio"]["mean"] == pytest.approx(12.0)
    assert out["R3"]["numbers"]["abs_log2_ratio"]["mean"] == pytest.approx(math.log2(1.2))
    assert out["R4"]["numbers"]["closer_than_dagger"]["mean"] == pytest.approx(0.2, abs=1e-3)
    assert out["final"]["numbers"]["zero_seeds"] == 5
    assert "at or below both baselines" in out["R1"]["sentence"]


def test_fail_and_undecided_sentences_say_so():
    fail = claims(_results("fail"))
    assert "fails for" in fail["R1"]["sentence"] and "collision rate vs DAgger" in fail["R1"]["sentence"]
    assert "more than a factor 2" in fail["R3"]["sentence"]
    und = claims(_results("undecided"))
    assert "undecided for" in und["R4"]["sentence"]
    assert "1 of 5" not in und["final"]["sentence"] and "4 of 5" in und["final"]["sentence"]


def test_r3_optimum_on_grid_edge_is_undecided():
    res = _results("hold")
    res["risk"][2]["classification"]["on_edge"] = True
    r3 = claims(res)["R3"]
    assert r3["holds"] is None and r3["numbers"]["edge_seeds"] == [3]
    assert "edge" in r3["sentence"] and "seed(s) 3" in r3["sentence"]


def test_all_perfect_methods_r1_not_measurable_r4_fails():
    res = _results("hold")
    for m in res["methods"].values():
        for curve in m["curve"]:
            for p in curve:
                p["collision_rate"] = p["departure_rate"] = 0.0
        m["bhattacharyya"] = [0.1] * 5
    out = claims(res)
    # no method has an event in any seed: no curve comparison can discriminate, so R1 is not measurable here
    assert out["R1"]["verdict"] == "undecided" and out["R1"]["measurable"] is False
    assert "not measurable here" in out["R1"]["sentence"] and "unknown number" not in out["R1"]["sentence"]
    assert out["R4"]["holds"] is False  # equal distances contradict a strict "<"


def test_missing_group_values_left_out_of_r2():
    res = _results("hold")
    res["risk"][0]["safety"]["inside"] = {"collision_rate": float("nan"), "departure_rate": None,
                                          "departure_duration_s": None}
    res["risk"][1]["safety"]["inside"]["collision_rate"] = 0.0
    r2 = claims(res)["R2"]
    diff = r2["numbers"]["collision_rate"]["outside-inside"]["diff"]
    assert diff["n"] == 4 and diff["per_seed"][0] is None and r2["holds"] is True
    assert r2["numbers"]["collision_rate"]["ratio"]["n_inf"] == 1
    assert "∞ in 1 seed(s)" in r2["sentence"]


def test_one_seed_everything_undecided():
    res = _results("hold")
    res["seeds"] = [1]
    res["risk"] = res["risk"][:1]
    for m in res["methods"].values():
        for k in ("curve", "final", "bhattacharyya"):
            m[k] = m[k][:1]
    out = claims(res)
    assert all(out[k]["holds"] is None for k in CLAIMS)
    assert "interval n/a" in out["R4"]["sentence"]


def test_bad_results_refused():
    with pytest.raises(DataError, match="seeds"):
        claims({"seeds": [], "methods": {}, "risk": []})
    res = _results("hold")
    del res["risk"]
    with pytest.raises(DataError, match="risk"):
        claims(res)
    res = _results("hold")
    res["methods"]["dagger"]["bhattacharyya"] = [0.1, 0.1]
    with pytest.raises(DataError, match="bhattacharyya"):
        claims(res)
    res = _results("hold")
    del res["methods"]["bc"]
    with pytest.raises(DataError, match="bc"):
        claims(res)
    res = _results("hold")
    del res["risk"][0]["classification"]["on_edge"]
    with pytest.raises(DataError, match="on_edge"):
        claims(res)


def test_summary_text_mentions_every_claim():
    for kind in ("hold", "fail", "undecided"):
        text = summary_text(claims(_results(kind)))
        for key in CLAIMS:
            assert f"**{key} (" in text
        word = {"hold": "holds", "fail": "fails", "undecided": "undecided"}[kind]
        assert text.count(f") {word}:**") == 5
        assert DECISION_RULE in text and "[" in text  # intervals are quoted


def test_r1_without_a_window_is_undecided():
    r1 = claims(_results("hold"), from_labels=50_000)["R1"]
    assert r1["holds"] is None and "could not be measured" in r1["sentence"]
    assert "50,000" in r1["statement"]


def test_a_fraction_s_interval_is_clipped_at_one():
    from hgd.evaluation.stats import seed_summary

    s = seed_summary([0.9, 1.0, 1.0], nonnegative=True, upper=1.0)
    assert s["ci"][1] == 1.0 and s["ci"][0] < s["mean"] < 1.0


# -- the two-level bootstrap over seeds and their test starts ----------------------------
def test_nested_bootstrap_hand_computed_cases():
    from hgd.evaluation.stats import nested_bootstrap

    # one seed, two starts with 0 and 1 events: a resampled total is 0, 1 or 2 (1/4, 1/2, 1/4)
    assert nested_bootstrap([[0, 1]]) == [0.0, 2.0]
    # starts that do not vary: no start-sampling error, the interval is the value
    assert nested_bootstrap([[1, 1], [1, 1]]) == [2.0, 2.0]
    # a rate: sum(events) / sum(metres); a seed with no start is left out; none at all: no interval
    assert nested_bootstrap([[0, 0], []], [[5.0, 5.0], []]) == [0.0, 0.0]
    assert nested_bootstrap([[], []]) is None
    # deterministic (a fixed generator seed), and another seed gives another draw
    data = ([[0, 1, 0, 2], [1, 0, 0, 0], [3, 0, 1, 0]], [[10.0, 12, 9, 11], [8, 10, 10, 12], [11, 9, 10, 10]])
    assert nested_bootstrap(*data) == nested_bootstrap(*data)
    assert nested_bootstrap(*data, seed=1) != nested_bootstrap(*data)
    with pytest.raises(DataError, match="den"):
        nested_bootstrap([[0, 1]], [[1.0]])


def test_nested_bootstrap_is_wider_than_the_seed_interval_when_starts_vary():
    from hgd.evaluation.stats import nested_bootstrap

    # two seeds with the same total (1 event each over their two starts): the Student-t interval over
    # seeds is [1, 1]; the starts vary (0 and 1), so the interval over seeds and starts is not:
    # the mean of two independent totals in {0, 1, 2} is 0 with probability 1/16 > 2.5 %, 2 likewise
    per_start = [[0, 1], [1, 0]]
    assert seed_summary([sum(s) for s in per_start], nonnegative=True)["ci"] == [1.0, 1.0]
    assert nested_bootstrap(per_start) == [0.0, 2.0]
    # with seeds that differ as well, the two-level interval still contains the seed-only bootstrap's
    per_start = [[0, 1, 0, 1], [2, 1, 2, 1], [1, 1, 0, 2]]
    lo, hi = nested_bootstrap(per_start)
    fixed = [[sum(s)] for s in per_start]  # one "start" per seed: only the seeds resampled
    flo, fhi = nested_bootstrap(fixed)
    assert lo <= flo and fhi <= hi and (hi - lo) > (fhi - flo)


def test_r3_gives_its_direction_and_a_power_based_seeds_needed():
    res = _results("hold")
    # log2(tau / optimum) per seed: -1.5, -1.2, -0.8, -1.0, 0.5 (tau below the optimum in 4 of 5, within 2x in 3)
    for r, x in zip(res["risk"], (-1.5, -1.2, -0.8, -1.0, 0.5)):
        r["tau"], r["classification"]["best_threshold_balanced_accuracy"] = 2.0 ** x, 1.0
        r["classification"]["on_edge"] = False
    r3 = claims(res)["R3"]
    assert r3["signed_log2"]["per_seed"] == pytest.approx([-1.5, -1.2, -0.8, -1.0, 0.5])
    assert r3["signed_log2"]["mean"] == pytest.approx(-0.8)
    assert r3["share_below"] == 0.8 and r3["share_above"] == 0.2 and r3["share_within_factor_2"] == 0.6
    # mean -0.8, s = 0.7906: the 95 % interval [-1.78, 0.18] straddles 0, so the direction is not decided
    assert r3["direction"] == "either"
    # |log2|: 1.5, 1.2, 0.8, 1.0, 0.5 -- mean 1.0: no effect against the bound 1, no number of seeds decides
    assert r3["verdict"] == "undecided" and r3["seeds_needed"] is None and r3["seeds_needed_more_than"] == SEEDS_CAP
    assert "below in 4, above in 1 and within a factor 2 in 3 of 5 seeds" in r3["sentence"]
    # all well below: tau 1/8 of the optimum -- direction below, and more than a factor 2 away
    for r, x in zip(res["risk"], (-3.0, -3.1, -2.9, -3.0, -3.2)):
        r["tau"] = 2.0 ** x
    below = claims(res)["R3"]
    assert below["direction"] == "below" and below["verdict"] == "fails"


def test_r3_seeds_needed_at_80_percent_power_by_hand():
    # |log2| per seed 1.3 +- 0.5 (values 0.8, 1.8, 1.3, 0.8, 1.8): mean 1.3, s = 0.5: effect (1.3 - 1) / 0.5 = 0.6;
    # the one-sample t-test at alpha 0.05 reaches 80 % power at n = 24 (0.6 is between the textbook's 0.5: 34
    # and 0.7: 19); most likely R3 fails (tau more than a factor 2 off)
    res = _results("hold")
    for r, x in zip(res["risk"], (0.8, 1.8, 1.3, 0.8, 1.8)):
        r["tau"], r["classification"]["best_threshold_balanced_accuracy"] = 2.0 ** x, 1.0
        r["classification"]["on_edge"] = False
    r3 = claims(res)["R3"]
    assert r3["verdict"] == "undecided"
    assert r3["seeds_needed"] == seeds_needed(0.3, float(np.std([0.8, 1.8, 1.3, 0.8, 1.8], ddof=1)))[0] == 24
    assert r3["decision_likely"] == "fails"
