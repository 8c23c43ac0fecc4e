"""Tests of hgd.evaluation.verdicts (four-word verdicts, seeds_needed, P(better)) on hand-computed cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import eval_config
from scipy import stats
from test_claims import NOISE, _results

from hgd.errors import ConfigError, DataError
from hgd.evaluation.claims import claims, summary_text
from hgd.evaluation.config import equivalence_margins, paper_results
from hgd.evaluation.stats import verdict_word
from hgd.evaluation.margins import margin, paper_relative_margins
from hgd.evaluation.verdicts import (
    SEEDS_CAP,
    combine,
    compare,
    measurable,
    needed_text,
    p_improvement,
    seeds_needed,
)

T95_DF2 = 2.919985580355516  # scipy.stats.t.ppf(0.95, 2)


def _diffs(d):
    """(a, b) with a - b = d exactly (b = 0)."""
    return list(d), [0.0] * len(d)


def test_holds_and_fails_by_hand():
    # d = [-2, -2, -2.5]: mean -13/6, s = 1/(2 sqrt 3), SE = 1/6; 95 %: -2.167 ± 4.303/6 = [-2.88, -1.45] < 0
    v = compare(*_diffs([-2, -2, -2.5]), "less", margin=0.1)
    assert v["verdict"] == "holds" and v["holds"] is True and "seeds_needed" not in v
    w = compare(*_diffs([-2, -2, -2.5]), "greater", margin=0.1)
    assert w["verdict"] == "fails" and w["holds"] is False


def test_equivalent_by_hand_and_undecided_with_a_narrower_margin():
    # d = [0.1, -0.1, 0]: mean 0, s = 0.1, SE = 0.1/sqrt 3 = 0.057735.
    # 95 %: ± 4.3027 x 0.057735 = ± 0.2484, straddles 0: not holds, not fails.
    # 90 %: ± 2.9200 x 0.057735 = ± 0.16859, inside (-1, 1): equivalent; not inside (-0.1, 0.1).
    v = compare(*_diffs([0.1, -0.1, 0.0]), "less", margin=1.0)
    assert v["ci90"] == pytest.approx([-T95_DF2 * 0.1 / math.sqrt(3), T95_DF2 * 0.1 / math.sqrt(3)])
    assert v["verdict"] == "equivalent" and "seeds_needed" not in v
    # what "equivalent" means for the claim: a strict "<" is absent at ±δ (fails), a "≤" is met ("at")
    assert v["outcome"] == "fails" and v["holds"] is False
    w = compare(*_diffs([0.1, -0.1, 0.0]), "less", margin=1.0, strict=False)
    assert w["verdict"] == "equivalent" and w["outcome"] == "holds" and w["holds"] is True
    u = compare(*_diffs([0.1, -0.1, 0.0]), "less", margin=0.1)
    # at mean 0, s = 0.1 and δ = 0.1 only equivalence can decide: TOST reaches 80 % power at 11 seeds (the plug-in
    # rule, the 90 % interval at the observed spread just inside ±δ, said 5); a strict "<" then fails
    assert u["verdict"] == "undecided" and u["seeds_needed"] == 11 and u["decision_likely"] == "fails"
    assert compare(*_diffs([0.1, -0.1, 0.0]), "less")["verdict"] == "undecided"  # no margin: never equivalent


def test_seeds_needed_at_80_percent_power_by_the_textbook_case():
    # one-sample two-sided t-test at alpha 0.05, effect size m / s = 1: 80 % power first at n = 10
    # (power 0.803, the standard table's, e.g. G*Power's; n = 9 gives 0.748); at m / s = 0.5, n = 34 (0.808)
    assert seeds_needed(1.0, 1.0) == (10, "exclude")
    assert seeds_needed(-0.5, 1.0) == (34, "exclude")
    assert seeds_needed(0.0, math.sqrt(2)) == (None, None)  # no effect and no margin: no number of seeds decides
    # the plug-in rule (the 95 % interval at the observed mean would just exclude 0) gives n = 7 for m / s = 1:
    # about 50 % power; the power rule asks for more
    v = compare(*_diffs([0.0, 2.0]), "less", margin=0.5)  # mean 1, s = sqrt 2: effect size 0.707
    assert v["verdict"] == "undecided" and v["seeds_needed"] == 18 and v["decision_likely"] == "fails"
    assert needed_text(v) == "18 seeds (80 % power; most likely fails)"


def test_seeds_needed_for_equivalence_reaches_the_power_by_simulation():
    # d = [-1, 1]: mean 0, s = sqrt 2, margin 1: only equivalence can decide; TOST's power at the N found is
    # >= 80 % and at N - 1 below it, checked by simulating the 90 % interval (normal differences)
    n, which = seeds_needed(0.0, math.sqrt(2), margin=1.0)
    assert which == "equivalent"
    rng = np.random.default_rng(0)

    def power(k: int) -> float:
        d = rng.normal(0.0, math.sqrt(2), size=(40_000, k))
        half = stats.t.ppf(0.95, k - 1) * d.std(axis=1, ddof=1) / math.sqrt(k)
        return float(np.mean((d.mean(axis=1) - half > -1) & (d.mean(axis=1) + half < 1)))

    assert power(n) >= 0.79 and power(n - 1) < 0.81
    assert compare(*_diffs([-1.0, 1.0]), "less", margin=1.0)["decision_likely"] == "fails"  # strict: equivalent fails


def test_seeds_needed_beyond_the_cap_and_unknown():
    far = compare(*_diffs([-1.0, 1.0001]), "less")  # mean 5e-5 against s ~ 1.41: billions of seeds
    assert far["seeds_needed"] is None and far["seeds_needed_more_than"] == SEEDS_CAP
    assert needed_text(far) == "more than 10,000 seeds"
    one = compare([1.0, None], [2.0, 0.0], "less", margin=1.0)  # one seed counted: no spread to extrapolate
    assert one["verdict"] == "undecided" and one["seeds_needed"] is None and "seeds_needed_more_than" not in one
    assert "unknown" not in needed_text(one)
    with pytest.raises(DataError, match="margin"):
        compare([1.0, 2.0], [0.0, 0.0], "less", margin=0.0)
    with pytest.raises(DataError):
        seeds_needed(math.nan, 1.0)


def test_a_part_without_events_in_most_seeds_is_not_measurable():
    # events in both groups are 0 in 3 of 5 seeds (60 % > 50 %): not measurable, no seeds_needed
    a, b = [0.0, 0.0, 0.0, 1e-4, 0.0], [0.0, 0.0, 0.0, 0.0, 2e-4]
    v = compare(a, b, "less", strict=False, margin=1e-4, events=True)
    assert v["measurable"] is False and v["no_event_share"] == 0.6 and v["outcome"] == "undecided"
    assert "seeds_needed" not in v
    # 2 of 5 silent: measurable
    assert compare([0.0, 0.0, 1.0, 1.0, 2.0], [0.0, 0.0, 2.0, 3.0, 3.0], "less", events=True)["measurable"] is True
    # a quantity undefined (None) in most seeds is not measurable either, counted or not
    assert measurable([None, None, 1.0], [1.0, 2.0, 3.0], events=False) == {"measurable": False,
                                                                            "no_event_share": pytest.approx(2 / 3)}
    assert compare([0.0] * 3, [0.0] * 3, "less", strict=False)["measurable"] is True  # not events: 0 is a value


def test_p_improvement_by_hand_and_deterministic():
    # d = [-1, -2, 0, 3] for "a < b": better, better, tie, worse -> [1, 1, 1/2, 0], mean 0.625
    p = p_improvement([-1.0, -2.0, 0.0, 3.0, None], "less")
    assert p["mean"] == 0.625 and p["n"] == 4
    assert 0.0 <= p["ci"][0] <= 0.625 <= p["ci"][1] <= 1.0
    assert json.dumps(p) == json.dumps(p_improvement([-1.0, -2.0, 0.0, 3.0, None], "less"))  # same bytes
    assert p_improvement([-1.0, -2.0, 0.0, 3.0], "greater")["mean"] == 0.375
    assert p_improvement([-1.0, -3.0], "less") == {"mean": 1.0, "ci": [1.0, 1.0], "n": 2}  # every seed better
    assert p_improvement([-1.0], "less") == {"mean": 1.0, "ci": None, "n": 1}
    assert compare([1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 3.0, 1.0], "less")["p_improvement"]["mean"] == 0.625


def test_combine_rule():
    h, f = {"verdict": "holds"}, {"verdict": "fails"}
    eq_strict = {"verdict": "equivalent", "outcome": "fails"}
    eq_loose = {"verdict": "equivalent", "outcome": "holds"}
    silent = {"verdict": "undecided", "outcome": "undecided", "measurable": False}
    u = lambda n, **k: {"verdict": "undecided", "seeds_needed": n, **k}  # noqa: E731
    assert combine([h, h]) == {"verdict": "holds", "holds": True, "measurable": True}
    assert combine([h, eq_loose]) == {"verdict": "holds", "holds": True, "measurable": True}  # "at or below": at
    assert combine([h, eq_strict])["verdict"] == "fails"  # "<": the difference is absent at ±δ
    assert combine([h, f, u(3)])["verdict"] == "fails"
    assert combine([h, silent])["verdict"] == "holds"  # a part that cannot discriminate is left out
    assert combine([silent, silent]) == {"verdict": "undecided", "holds": None, "measurable": False,
                                         "seeds_needed": None}
    assert combine([h, u(7, decision_likely="holds"), u(12, decision_likely="fails")]) == {
        "verdict": "undecided", "holds": None, "measurable": True, "seeds_needed": 12, "decision_likely": "fails"}
    # parts pointing different ways: the claim fails at the first part to fail, whatever the others need
    assert combine([u(7, decision_likely="fails"), u(12, decision_likely="holds"), u(9, decision_likely="fails")]) == {
        "verdict": "undecided", "holds": None, "measurable": True, "seeds_needed": 7, "decision_likely": "fails"}
    assert combine([u(7), u(None)])["seeds_needed"] is None
    assert combine([u(7), u(None, seeds_needed_more_than=SEEDS_CAP)])["seeds_needed_more_than"] == SEEDS_CAP


def test_verdict_word_reads_the_four_words_and_old_files():
    assert [verdict_word({"verdict": w, "holds": None}) for w in ("equivalent", "undecided")] == ["equivalent",
                                                                                                  "undecided"]
    assert [verdict_word({"holds": v}) for v in (True, False, None)] == ["holds", "fails", "undecided"]
    assert verdict_word("fails") == "fails" and verdict_word(True) == "holds" and verdict_word({}) == "undecided"


def test_r1_gives_every_seed_a_value_when_a_method_stops_below_12000_labels():
    res = _results("hold")
    # seed 4: HG-DAgger gathered only 1,500 labels past D_BC; its curve ends at 11,500
    res["methods"]["hgdagger"]["curve"][3] = [p for p in res["methods"]["hgdagger"]["curve"][3] if p["labels"] <= 10_000]
    res["methods"]["hgdagger"]["curve"][3].append({"labels": 11_500, "collision_rate": 1e-3, "departure_rate": 2e-3})
    r1 = claims(res)["R1"]
    rate = r1["numbers"]["collision_rate"]
    assert rate["windows"][3] == [10_000.0, 11_500.0]  # the range all three curves reached in that seed
    diff = rate["hgdagger-dagger"]["diff"]
    assert diff["n"] == 5 and None not in diff["per_seed"]
    assert r1["verdict"] == "holds"
    # the paper's floor of 12,000 labels (optional) leaves that seed out
    floored = claims(res, from_labels=12_000)["R1"]["numbers"]["collision_rate"]
    assert floored["windows"][3] is None and floored["hgdagger-dagger"]["diff"]["n"] == 4


def test_an_equivalent_strict_claim_fails_and_its_words():
    res = _results("hold")
    # distances within 3e-4 of each other in every seed: well within δ = 0.0494 x 0.1
    for m, sign in (("hgdagger", 1.0), ("dagger", -1.0), ("bc", 0.0)):
        res["methods"][m]["bhattacharyya"] = [0.1 + sign * 1e-4 * x for x in NOISE]
    out = claims(res)
    r4 = out["R4"]
    part = r4["numbers"]["hgdagger-dagger"]
    assert part["verdict"] == "equivalent" and part["outcome"] == "fails" and part["strict"] is True
    assert r4["verdict"] == "fails" and r4["holds"] is False  # the claimed order is absent at ±δ
    rule = part["margin_rule"]
    assert rule["reference"] == "dagger" and rule["relative"] == equivalence_margins()["bhattacharyya"]
    assert part["margin"] == pytest.approx(rule["relative"] * np.mean(res["methods"]["dagger"]["bhattacharyya"]))
    assert "the claimed difference is absent for HG-DAgger < DAgger" in r4["sentence"]
    assert "**R4 (Bhattacharyya order) fails:**" in summary_text(out)
    assert json.dumps(out) == json.dumps(claims(res))  # byte-identical for the same input
    narrow = claims(res, margins={"bhattacharyya": 1e-5})["R4"]  # δ = 1e-6: a mean difference of 0 needs > 10,000
    assert narrow["verdict"] == "undecided" and narrow["seeds_needed_more_than"] == SEEDS_CAP


def test_r1_with_an_equivalent_part_holds():
    res = _results("hold")
    # HG-DAgger's departure curve equals DAgger's up to tiny noise: "at or below" is met at ±δ
    for seed, (hg, dg) in enumerate(zip(res["methods"]["hgdagger"]["curve"], res["methods"]["dagger"]["curve"])):
        for p, q in zip(hg, dg):
            p["departure_rate"] = q["departure_rate"] = 1e-3
            p["departure_rate"] += 1e-7 * NOISE[seed]
    r1 = claims(res)["R1"]
    part = r1["numbers"]["departure_rate"]["hgdagger-dagger"]
    assert part["verdict"] == "equivalent" and part["outcome"] == "holds" and part["strict"] is False
    assert r1["verdict"] == "holds"
    assert "which satisfies 'at or below'" in r1["sentence"]


def test_margins_follow_the_written_rule_and_bad_values_name_the_key():
    # re-derived from paper_results.json: half the smallest |lower - higher| / higher of the claim's pairs
    paper, m = paper_results(), equivalence_margins()
    drive, safety = paper["driving"], paper["safety"]
    assert m["collision_rate"] == m["departure_rate"] == 0.5  # HG-DAgger 0 against 1.020e-3 and 0.973e-3
    assert m["bhattacharyya"] == pytest.approx((0.1173 - 0.1057) / 0.1173 / 2)  # DAgger vs BC is the smaller
    assert m["bhattacharyya"] == pytest.approx(min((drive["dagger"]["bhattacharyya"] - drive["hgdagger"]["bhattacharyya"])
                                                   / drive["dagger"]["bhattacharyya"],
                                                   (drive["bc"]["bhattacharyya"] - drive["dagger"]["bhattacharyya"])
                                                   / drive["bc"]["bhattacharyya"]) / 2)
    for q in ("collision_rate", "departure_rate", "departure_duration_s"):
        assert m[f"safety.{q}"] == pytest.approx((safety["outside"][q] - safety["inside"][q]) / safety["outside"][q] / 2)
    assert m == pytest.approx(paper_relative_margins(paper))
    assert margin(0.5, [1e-3, 3e-3, None]) == {"relative": 0.5, "reference_mean": 2e-3, "delta": 1e-3}
    assert margin(0.5, [0.0, 0.0])["delta"] is None  # a higher group at 0: no margin
    with pytest.raises(ConfigError, match="eval.margins.collision_rate"):
        eval_config(margins__collision_rate=0.0)
    assert equivalence_margins(eval_config(margins__bhattacharyya=0.01))["bhattacharyya"] == 0.01
