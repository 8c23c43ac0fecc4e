"""Tests of hgd.evaluation.verdicts (four-word verdicts, seeds_needed, P(better)) on hand-computed cases."""

from __future__ import annotations

import json
import math

import pytest
from test_claims import NOISE, _results

from hgd.errors import ConfigError, DataError
from hgd.evaluation.claims import claims, summary_text
from hgd.evaluation.config import EvalConfig, equivalence_margins, paper_results
from hgd.evaluation.stats import verdict_word
from hgd.evaluation.verdicts import (
    SEEDS_CAP,
    combine,
    compare,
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
    assert v["verdict"] == "equivalent" and v["holds"] is None and "seeds_needed" not in v
    u = compare(*_diffs([0.1, -0.1, 0.0]), "less", margin=0.1)
    assert u["verdict"] == "undecided"
    # seeds needed at mean 0, s = 0.1, delta = 0.1: t_{0.95,N-1} x 0.1 / sqrt(N) < 0.1 <=> t_{0.95,N-1} < sqrt(N);
    # N = 3: 2.920 > 1.732; N = 4: t_{0.95,3} = 2.353 > 2; N = 5: t_{0.95,4} = 2.132 < 2.236: 5 seeds
    assert u["seeds_needed"] == 5
    assert compare(*_diffs([0.1, -0.1, 0.0]), "less")["verdict"] == "undecided"  # no margin: never equivalent


def test_seeds_needed_by_hand():
    # d = [0, 2]: mean 1, s = sqrt 2. Undecided at n = 2 (12.7 x sqrt2/sqrt2 = 12.7 > 1). The 95 % interval
    # excludes 0 when t_{0.975,N-1} sqrt(2) / sqrt(N) < 1 <=> t_{0.975,N-1} < sqrt(N / 2):
    # N = 10: t_{0.975,9} = 2.262 > sqrt 5 = 2.236; N = 11: t_{0.975,10} = 2.228 < sqrt 5.5 = 2.345: 11 seeds.
    # A margin 0.5 below the mean 1 cannot be met, so equivalence never comes first.
    v = compare(*_diffs([0.0, 2.0]), "less", margin=0.5)
    assert v["verdict"] == "undecided" and v["seeds_needed"] == 11
    assert needed_text(v) == "11 seeds"
    # d = [-1, 1]: mean 0 never excludes 0; with delta = 1 the 90 % interval lies within +-1 when
    # t_{0.95,N-1} < sqrt(N / 2): N = 7: 1.943 > 1.871; N = 8: t_{0.95,7} = 1.895 < 2: 8 seeds.
    assert compare(*_diffs([-1.0, 1.0]), "less", margin=1.0)["seeds_needed"] == 8
    assert seeds_needed(0.0, math.sqrt(2), margin=1.0) == 8
    assert seeds_needed(0.0, math.sqrt(2)) is None  # no effect and no margin: no number of seeds decides


def test_seeds_needed_beyond_the_cap_and_unknown():
    far = compare(*_diffs([-1.0, 1.0001]), "less")  # mean 5e-5 against s ~ 1.41: billions of seeds
    assert far["seeds_needed"] is None and far["seeds_needed_more_than"] == SEEDS_CAP
    assert needed_text(far) == "more than 10,000 seeds"
    one = compare([1.0, None], [2.0, 0.0], "less", margin=1.0)  # one seed counted: no spread to extrapolate
    assert one["verdict"] == "undecided" and one["seeds_needed"] is None and "seeds_needed_more_than" not in one
    assert needed_text(one) == "an unknown number of seeds"
    with pytest.raises(DataError, match="margin"):
        compare([1.0, 2.0], [0.0, 0.0], "less", margin=0.0)
    with pytest.raises(DataError):
        seeds_needed(math.nan, 1.0)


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
    h, f, e = {"verdict": "holds"}, {"verdict": "fails"}, {"verdict": "equivalent"}
    u = lambda n, **k: {"verdict": "undecided", "seeds_needed": n, **k}  # noqa: E731
    assert combine([h, h]) == {"verdict": "holds", "holds": True}
    assert combine([h, f, u(3)]) == {"verdict": "fails", "holds": False}
    assert combine([e, e]) == {"verdict": "equivalent", "holds": None}
    assert combine([h, u(7), e, u(12)]) == {"verdict": "undecided", "holds": None, "seeds_needed": 12}
    assert combine([u(7), u(None)])["seeds_needed"] is None
    assert combine([u(7), u(None, seeds_needed_more_than=SEEDS_CAP)])["seeds_needed_more_than"] == SEEDS_CAP
    # decided but mixed: more seeds at these effects would not change it
    assert combine([h, e]) == {"verdict": "undecided", "holds": None, "seeds_needed": None}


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


def test_an_equivalent_claim_and_its_words():
    res = _results("hold")
    # distances within 3e-4 of each other in every seed: well within delta = 0.0058
    for m, sign in (("hgdagger", 1.0), ("dagger", -1.0), ("bc", 0.0)):
        res["methods"][m]["bhattacharyya"] = [0.1 + sign * 1e-4 * x for x in NOISE]
    out = claims(res)
    r4 = out["R4"]
    assert r4["verdict"] == "equivalent" and r4["holds"] is None and "seeds_needed" not in r4
    assert r4["numbers"]["hgdagger-dagger"]["margin"] == equivalence_margins()["bhattacharyya"]
    assert "**R4 (Bhattacharyya order) equivalent:**" in summary_text(out)
    assert "δ = 0.0058" in summary_text(out)
    assert json.dumps(out) == json.dumps(claims(res))  # byte-identical for the same input
    narrow = claims(res, margins={"bhattacharyya": 1e-5})["R4"]
    assert narrow["verdict"] == "undecided" and narrow["seeds_needed"] > 5


def test_margins_follow_the_written_rule_and_bad_values_name_the_key():
    paper, m = paper_results(), equivalence_margins()
    drive, safety = paper["driving"], paper["safety"]
    for q in ("collision_rate", "departure_rate", "bhattacharyya"):
        pairs = (("hgdagger", "dagger"), ("hgdagger", "bc")) if q != "bhattacharyya" else (("hgdagger", "dagger"),
                                                                                           ("dagger", "bc"))
        assert m[q] == pytest.approx(min(abs(drive[a][q] - drive[b][q]) for a, b in pairs) / 2)
    for q in ("collision_rate", "departure_rate", "departure_duration_s"):
        assert m[f"safety.{q}"] == pytest.approx((safety["outside"][q] - safety["inside"][q]) / 2)
    with pytest.raises(ConfigError, match="eval.equivalence_collision_rate"):
        EvalConfig(equivalence_collision_rate=0.0)
    assert equivalence_margins(EvalConfig(equivalence_bhattacharyya=0.01))["bhattacharyya"] == 0.01
