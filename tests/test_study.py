"""The condition study: its design, its checks before any work, its outputs, resuming."""

from __future__ import annotations

import json
import re

import pytest
import yaml

from hgd.errors import ConfigError, DataError
from pipeline import study
from pipeline.base import config as C
from pipeline.studies import units as study_units
from pipeline.reporting.study import BEST_OTHER
from pipeline.tracking.provenance import science_sha256
from pipeline.studies.spec import compose_condition, read_spec


def spec(tmp_path, **changes):
    doc = {"seeds": [1], "methods": ["bc", "dagger", "hgdagger"], "base": ["protocol=smoke", "eval=smoke", "protocol.seeds=[1]"],
           "factors": {"eval_starts": {"nominal": ["eval.starts=nominal"], "random": ["eval.starts=random"]}},
           "design": "full", **changes}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_half_design_keeps_the_conditions_of_even_parity():
    factors = {f: {"lo": [f"{f}=0"], "hi": [f"{f}=1"]} for f in "abc"}
    full = study.conditions({"factors": factors, "design": "full"})
    half = study.conditions({"factors": factors, "design": "half"})
    assert len(full) == 8 and len(half) == 4
    # the last factor's level is the parity of the others': lo-lo-lo, lo-hi-hi, hi-lo-hi, hi-hi-lo
    assert [c["name"] for c in half] == ["lo-lo-lo", "lo-hi-hi", "hi-lo-hi", "hi-hi-lo"]
    assert half[1]["overrides"] == ["a=0", "b=1", "c=1"]


@pytest.mark.parametrize(("changes", "message"), [
    ({"factors": {}, "extra": []}, "no condition"),
    ({"factors": {"x": {"only": []}}}, "exactly two levels"),
    ({"design": "third"}, "design"),
    ({"extra": [{"overrides": []}]}, "needs a name"),
    ({"seeds": []}, "seeds"),
    # levels' overrides as a bare string: named by the spec's key, not by Hydra's parser on one of its letters
    ({"factors": {"x": {"lo": "eval.starts=nominal", "hi": ["eval.starts=random"]}}},
     "study spec `factors.x.lo`: expected a list of overrides"),
    ({"base": ["protocol=smoke", 3]}, "study spec `base`: expected a list of overrides"),
    ({"extra": [{"name": "e", "overrides": "eval.starts=random"}]}, "study spec `extra.e.overrides`"),
])
def test_a_bad_spec_is_refused_before_any_work(tmp_path, capsys, changes, message):
    with pytest.raises(SystemExit) as exit_:
        study.main([f"spec={spec(tmp_path, **changes)}", f"out={tmp_path / 'out'}"])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_condition_that_does_not_compose_is_named_before_any_work(tmp_path, capsys):
    bad = spec(tmp_path, extra=[{"name": "typo", "overrides": ["eval.startz=random"]}])
    with pytest.raises(SystemExit):
        study.main([f"spec={bad}", f"out={tmp_path / 'out'}"])
    assert "study condition 'typo'" in capsys.readouterr().err and not (tmp_path / "out").exists()
    with pytest.raises(SystemExit):
        study.main([f"spec={spec(tmp_path)}", "only=nope", f"out={tmp_path / 'out'}"])
    assert "unknown study condition(s) nope" in capsys.readouterr().err


def test_a_condition_whose_p_clips_the_experts_driving_is_refused_naming_it(tmp_path, capsys):
    """A heading limit set below the expert's own lane changes leaves its D_BC outside P: the study stops
    at that condition's permitted stage, naming the condition and the key."""
    clipped = spec(tmp_path, factors={}, extra=[{"name": "tight", "methods": ["bc"],
                                                 "overrides": ["expert.gate.max_heading=0.2"]}])
    with pytest.raises(SystemExit):
        study.main([f"spec={clipped}", f"out={tmp_path / 'out'}", "jobs=1"])
    err = capsys.readouterr().err
    assert "study condition 'tight'" in err and "expert.gate.max_heading=0.2" in err, err


@pytest.mark.slow
def test_a_two_condition_study_writes_its_files_and_resumes_without_recomputing(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    track = f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}"
    result = study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1", track])
    assert [c["name"] for c in result["conditions"]] == ["nominal", "random"]
    saved = json.loads((out / "study.json").read_text())
    for c in saved["conditions"]:
        assert set(c) >= {"name", "overrides", "methods", "claims"}
        assert set(c["methods"]) == {"bc", "dagger", "hgdagger"}
        assert set(c["methods"]["hgdagger"]["final"]["collision_rate"]) >= {"mean", "ci", "per_seed"}
        assert set(c["claims"]) == {"R1", "R2", "R3", "R4", "final"}
        # the same figures as results.json's (issue 23): the expert's share outside P, the lane-line share
        assert set(c["world"]["expert_outside_p"]) >= {"mean", "ci", "per_seed"}
        assert c["world"]["expert_outside_p"]["mean"] <= 1e-3
        assert set(c["methods"]["bc"]["final"]["lane_line_share"]) >= {"mean", "ci", "per_seed"}
    assert "| nominal |" in (out / "study.md").read_text() and (out / "study.png").exists()

    def must_not_run(*args, **kwargs):
        raise AssertionError("a finished condition was recomputed")

    monkeypatch.setattr(study_units, "run_stages", must_not_run)
    again = study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1", track])
    assert again["conditions"] == result["conditions"]
    # the study and each condition say what they ran at
    assert set(saved) >= {"git_commit", "fingerprint"} and all(c["fingerprint"] and c["git_commit"] for c in saved["conditions"])
    # the hgd sources every summarised condition finished at: each condition's own report says the same
    assert saved["hgd_sha256"] == science_sha256() and len(saved["hgd_sha256"]) == 64
    assert all(json.loads((out / c["name"] / "report" / "results.json").read_text())["hgd_sha256"] == saved["hgd_sha256"]
               == c["hgd_sha256"] for c in saved["conditions"])
    # a condition that is not done at the launcher's fingerprint when the run ends (a worker with another
    # checkout): no summary mixes it in, the run fails naming it and study.json stays as it was
    before = (out / "study.json").read_bytes()
    real_state = study.state
    monkeypatch.setattr(study, "state", lambda c, cfg, root: "stale" if c["name"] == "random" else real_state(c, cfg, root))
    with pytest.raises(SystemExit) as stopped:
        study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1", track])
    assert stopped.value.code == 1 and "condition(s) random finished at another fingerprint" in capsys.readouterr().err
    assert (out / "study.json").read_bytes() == before
    monkeypatch.setattr(study, "state", real_state)
    assert study.main(["--status", f"spec={spec(tmp_path)}", f"out={out}"])["conditions"] == {"nominal": "done", "random": "done"}
    # a condition finished at another fingerprint is stale: named by --status, refused by a summary, recomputed by a run
    done = out / "random" / "done.json"
    done.write_text(json.dumps({**json.loads(done.read_text()), "fingerprint": "another"}))
    status = study.main(["--status", f"spec={spec(tmp_path)}", f"out={out}"])
    assert status["conditions"] == {"nominal": "done", "random": "stale"} and status["seconds_left"] > 0
    with pytest.raises(SystemExit):
        study.main([f"spec={spec(tmp_path)}", f"out={out}", "summarise=true"])
    assert "study condition 'random' is stale" in capsys.readouterr().err
    ran = []
    monkeypatch.setattr(study_units, "run_stages", lambda stages, cfg, layout, **kw: ran.append(layout.root.name))
    study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1", track])  # the stub recomputes nothing itself
    assert ran == ["random"]  # the stale one recomputed, the finished one skipped
    assert study.main(["--status", f"spec={spec(tmp_path)}", f"out={out}"])["stale"] == 0


@pytest.mark.slow(seconds=120)
def test_a_study_stopped_after_its_first_condition_resumes_with_it_skipped(tmp_path, monkeypatch):
    out = tmp_path / "out"
    track = f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}"
    study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1", track, "only=nominal"])  # as if stopped after it
    assert study.main(["--status", f"spec={spec(tmp_path)}", f"out={out}"])["conditions"] == {"nominal": "done",
                                                                                               "random": "to do"}
    computed = []
    real = study_units.compute
    monkeypatch.setattr(study_units, "compute", lambda unit: computed.append(unit.cond["name"]) or real(unit))
    result = study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1", track])
    assert computed == ["random"] and [c["name"] for c in result["conditions"]] == ["nominal", "random"]


def test_a_condition_whose_hgd_sources_change_while_it_runs_is_not_finished(tmp_path, monkeypatch):
    class Sources:  # the hash the worker started with, and the sources on disk when its stages end
        def __call__(self):
            return "before"

        def __wrapped__(self):
            return "after"

    monkeypatch.setattr(study_units, "science_sha256", Sources())
    monkeypatch.setattr(study_units, "run_stages", lambda *args, **kwargs: None)
    cond = {"name": "c", "overrides": [], "methods": ["bc"], "levels": {}}
    unit = study_units.Unit(cond, C.compose(["protocol=smoke", "eval=smoke"]), tmp_path)
    with pytest.raises(DataError, match="study condition 'c': the hgd sources changed while it ran"):
        study_units.compute(unit)
    assert not (tmp_path / "c" / "done.json").exists()


def test_the_report_sets_the_studys_main_condition_beside_the_main_job_seed_by_seed():
    from pipeline.reporting.study import overlap

    final = lambda per_seed: {k: {"per_seed": per_seed} for k in ("collision_rate", "departure_rate", "progress")}  # noqa: E731
    study_doc = {"seeds": [2, 3], "conditions": [{"name": "main", "methods": {"bc": {"final": final([0.5, 0.25])}}}]}
    main = {"seeds": [1, 2, 3], "methods": {"bc": {"final": final([9.0, 0.5, 0.25])}}}
    lines = overlap(study_doc, main)
    assert "at the seeds both ran (2, 3)" in lines[0] and "identical in every figure" in lines[0]
    assert "| bc | collisions /m | 0.5, 0.25 | 0.5, 0.25 | identical |" in lines
    main["methods"]["bc"]["final"]["progress"]["per_seed"] = [9.0, 0.5, 0.26]
    lines = overlap(study_doc, main)
    assert "**not identical**" in lines[0] and "| bc | progress | 0.5, 0.25 | 0.5, 0.26 | **differs** |" in lines
    assert overlap({"seeds": [1], "conditions": []}, main) == []  # no `main` condition: nothing to set beside
    assert "share no training seed" in overlap({**study_doc, "seeds": [7, 8]}, main)[0]


# -- main effects (hgd.evaluation.effects) on a hand-computed 2^(3-1) half fraction -----------------
HALF = [{"a": "lo", "b": "lo", "c": "lo"}, {"a": "lo", "b": "hi", "c": "hi"},
        {"a": "hi", "b": "lo", "c": "hi"}, {"a": "hi", "b": "hi", "c": "lo"}]
PAIRS = {f: ["lo", "hi"] for f in "abc"}


def test_main_effects_of_a_half_fraction_by_hand():
    from hgd.evaluation.effects import main_effects

    # condition means 2, 4, 6, 9; within-condition sums of squares 2, 0, 2, 2 over 2 seeds each
    fx = main_effects(HALF, [[1, 3], [4, 4], [5, 7], [8, 10]], PAIRS)
    assert fx["a"]["effect"] == pytest.approx((6 + 9) / 2 - (2 + 4) / 2)  # 4.5
    assert fx["b"]["effect"] == pytest.approx((4 + 9) / 2 - (2 + 6) / 2)  # 2.5
    assert fx["c"]["effect"] == pytest.approx((4 + 6) / 2 - (2 + 9) / 2)  # -0.5
    # pooled s^2 = 6 / 4 = 1.5 on 4 df; SE^2 = 1.5 * (2 * (1/2) / 2^2 + 2 * (1/2) / 2^2) = 0.75; t_{0.975,4} = 2.776445
    half = 2.776445 * 0.75 ** 0.5
    assert fx["a"]["df"] == 4 and fx["a"]["ci"] == pytest.approx([4.5 - half, 4.5 + half], abs=1e-5)
    assert fx["c"]["ci"] == pytest.approx([-0.5 - half, -0.5 + half], abs=1e-5)
    assert (fx["a"]["mean_low"], fx["a"]["mean_high"], fx["a"]["k_low"]) == (3.0, 7.5, 2)


def test_a_missing_seed_counts_for_the_mean_not_the_variance():
    from hgd.evaluation.effects import main_effect

    e = main_effect(HALF, [[1, 3], [4, None], [5, 7], [8, 10]], "a", ["lo", "hi"])
    # df = 1 + 0 + 1 + 1 = 3, pooled s^2 = 6 / 3 = 2; SE^2 = 2 * ((1/2 + 1) / 4 + (1/2 + 1/2) / 4) = 1.25
    half = 3.182446 * 1.25 ** 0.5
    assert e["effect"] == pytest.approx(4.5) and e["ci"] == pytest.approx([4.5 - half, 4.5 + half], abs=1e-5)
    one_seed = main_effect(HALF, [[1], [4], [5], [8]], "a", ["lo", "hi"])
    assert one_seed["effect"] == pytest.approx(4.0) and one_seed["ci"] is None and one_seed["df"] == 0
    empty = main_effect(HALF, [[None], [None], [5], [8]], "a", ["lo", "hi"])
    assert empty["effect"] is None and empty["k_low"] == 0


def test_effects_refuse_a_level_outside_the_factor():
    from hgd.errors import DataError
    from hgd.evaluation.effects import claim_counts, main_effect

    with pytest.raises(DataError, match="'mid'"):
        main_effect([{"a": "mid"}], [[1.0]], "a", ["lo", "hi"])
    with pytest.raises(DataError, match="two distinct"):
        claim_counts([{"a": "lo"}], [{}], {"a": ["lo", "lo"]}, ["R1"])


def test_claim_counts_per_level_and_the_best_other_method():
    from hgd.evaluation.effects import best_other_difference, claim_counts

    verdicts = [{"R1": True}, {"R1": False}, {"R1": None}, {"R1": True}]
    counts = claim_counts(HALF, verdicts, {"a": ["lo", "hi"]}, ["R1", "final"])
    assert counts["a"]["lo"]["R1"] == {"holds": 1, "fails": 1, "undecided": 0}
    assert counts["a"]["hi"]["R1"] == {"holds": 1, "fails": 0, "undecided": 1}
    # a missing claim is undecided
    assert counts["a"]["hi"]["final"] == {"holds": 0, "fails": 0, "undecided": 2}
    words = [{"R1": {"verdict": "equivalent", "holds": None}}, {"R1": "fails"}, {"R1": {"holds": True}}, {}]
    counts = claim_counts(HALF, words, {"a": ["lo", "hi"]}, ["R1"])  # a claim's dict, a word, an old file's holds
    assert counts["a"]["lo"]["R1"] == {"holds": 0, "fails": 1, "equivalent": 1, "undecided": 0}
    best, diff = best_other_difference([1.0, 2.0, None], {"dagger": [5.0, 5.0, 5.0], "bc": [0.0, 3.0, 1.0]})
    assert best == "bc" and diff == [1.0, -1.0, None]


def test_a_condition_without_the_papers_methods_shows_no_verdict_in_study_md():
    from hgd.algorithms.methods import PAPER_METHODS
    from pipeline.studies.summary import render

    undecidable = {k: {"verdict": "undecided", "sentence": "undecidable: a paper method was not evaluated"}
                   for k in ("R1", "R2", "R3", "R4", "final")}
    conds = [{"name": "all", "overrides": [], "methods": _results({m: [1.0] for m in PAPER_METHODS}, True)["methods"],
              "claims": {k: {"verdict": "holds"} for k in undecidable}},
             {"name": "r5", "overrides": ["schedule=linear"], "methods": _results({"dagger": [1.0]}, None)["methods"],
              "claims": undecidable}]
    rows = {line.split(" | ")[0]: line for line in render({"seeds": [1], "conditions": conds}).splitlines()}
    assert rows["| all"].startswith("| all | holds | holds | holds | holds | holds | ")
    assert rows["| r5"].startswith("| r5 | – | – | – | – | – | ")  # not "undecided": nothing to decide


def _results(coll: dict[str, list[float]], holds: bool | None) -> dict:
    summary = lambda v: {"mean": sum(v) / len(v), "ci": None, "per_seed": v, "n": len(v)}  # noqa: E731
    methods = {m: {"final": {k: summary(v) for k in ("collision_rate", "departure_rate", "progress")},
                   "learning_curve": [], "training": {"labels": summary([100.0 * x for x in v])}}
               for m, v in coll.items()}
    return {"methods": methods, "claims": {k: {"holds": holds} for k in ("R1", "R2", "R3", "R4", "final")}}


def test_summarise_rebuilds_the_summary_with_effects_from_finished_conditions(tmp_path, capsys):
    out = tmp_path / "out"
    values = {"nominal": ({"hgdagger": [1.0, 3.0], "dagger": [4.0, 6.0], "bc": [2.0, 2.0]}, True),
              "random": ({"hgdagger": [5.0, 7.0], "dagger": [4.0, 4.0], "bc": [9.0, 9.0]}, None)}
    path = spec(tmp_path, seeds=[1, 2])
    doc = read_spec(path)
    marks = {c["name"]: study_units.fingerprint(compose_condition(c, doc["seeds"]), c) for c in study.conditions(doc)}
    for name, (coll, holds) in values.items():
        (out / name).mkdir(parents=True)
        (out / name / "results.json").write_text(json.dumps(_results(coll, holds)))
        (out / name / "done.json").write_text(json.dumps({"name": name, "fingerprint": marks[name]}))  # today's
    result = study.main([f"spec={path}", f"out={out}", "summarise=true"])
    fx = result["effects"]
    # hgdagger: random mean 6 - nominal mean 2; pooled s^2 = (2 + 2) / 2 = 2, SE^2 = 2 * (1/2 + 1/2) = 2, t_{0.975,2} = 4.302653
    e, half = fx["quantities"]["hgdagger.collision_rate"]["eval_starts"], 4.302653 * 2 ** 0.5
    assert e["effect"] == pytest.approx(4.0) and e["ci"] == pytest.approx([4 - half, 4 + half], abs=1e-5)
    assert fx["quantities"]["hgdagger.labels"]["eval_starts"]["effect"] == pytest.approx(400.0)
    # best other: bc (mean 2) in nominal, dagger (mean 4) in random; hgdagger - it: [-1, 1] and [1, 3]
    assert fx["best_other"] == {"nominal": "bc", "random": "dagger"}
    assert fx["quantities"][BEST_OTHER]["eval_starts"]["effect"] == pytest.approx(2.0 - 0.0)
    assert fx["claims"]["eval_starts"]["nominal"]["R1"] == {"holds": 1, "fails": 0, "undecided": 0}
    text = (out / "study.md").read_text()
    assert "## Main effects" in text and "| hgdagger.collision_rate | +4 [-2.1, +10] |" in text
    assert "| eval_starts = random | 0/0/1 |" in text
    assert json.loads((out / "study.json").read_text())["effects"] == fx


def test_summarise_refuses_an_unfinished_condition_naming_it(tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        study.main([f"spec={spec(tmp_path)}", f"out={out}", "summarise=true"])
    assert exit_.value.code == 2 and "study condition 'nominal' has not finished" in capsys.readouterr().err
    assert not (out / "study.json").exists()


def test_the_report_section_renders_the_study_and_says_how_to_produce_it_when_missing(tmp_path):
    from pipeline.reporting.study import study_section

    missing = "\n".join(study_section(tmp_path / "study.json"))
    assert "is missing" in missing and "python -m pipeline.study" in missing
    (tmp_path / "bad.json").write_text("{")
    assert "could not be read" in "\n".join(study_section(tmp_path / "bad.json"))
    progress = lambda p: {"final": {"progress": {"mean": p}}}  # noqa: E731
    conds = [{"name": f"{e}-{t}", "levels": {"eval_starts": e, "train_starts": t},
              "methods": {"dagger": progress(p)}, "claims": {"R1": h, "final": {"holds": True}}}
             for (e, t, p, h) in [("nominal", "nominal", 0.9, {"holds": True}), ("nominal", "random", 0.8, {"holds": False}),
                                  ("random", "nominal", 0.05, {"verdict": "equivalent", "holds": None}),
                                  ("random", "random", 0.7, {"verdict": "undecided", "holds": None})]]
    conds.append({"name": "r5", "levels": {}, "overrides": ["schedule=linear"], "methods": {"dagger": progress(0.1)},
                  "claims": {}})
    # the main job's own condition and one that names the main job's own schedule: not R5 conditions
    conds.append({"name": "main", "levels": {}, "overrides": [], "methods": {"dagger": progress(0.6)}, "claims": {}})
    conds.append({"name": "paper", "levels": {}, "overrides": ["+schedule=exponential"],
                  "methods": {"dagger": progress(0.6)}, "claims": {}})
    effect = {"effect": -0.45, "ci": [-0.6, -0.3]}
    doc = {"seeds": [1, 2], "conditions": conds,
           "effects": {"rule": "RULE.", "factors": [["eval_starts", ["nominal", "random"]]],
                       "quantities": {"dagger.progress": {"eval_starts": effect}}}}
    (tmp_path / "study.json").write_text(json.dumps(doc))
    text = "\n".join(study_section(tmp_path / "study.json"))
    assert "4 factorial conditions over training seeds 1, 2" in text
    assert "| claim | holds | fails | undecided | equivalent |" in text  # an older study's word, in its own column
    assert "| R1 | 1 | 1 | 1 | 1 |" in text and "| final | 4 | 0 | 0 | 0 |" in text
    assert "| DAgger progress | **-0.45 [-0.6, -0.3]** |" in text
    # R5: random evaluation with nominal training starts (0.05) against the other three (0.8), the extra 0.10
    assert "averages 0.05 in the 1 conditions" in text and "against 0.80 in the other 3" in text and "0.10–0.10" in text
    assert "Its lowest factorial conditions are random-nominal (0.05) and random-random (0.70)" in text


def test_the_r5_paragraph_knows_the_main_jobs_schedule():
    from pipeline.reporting.study import MAIN_SCHEDULE

    assert C.compose([]).methods.dagger.schedule.kind == MAIN_SCHEDULE


def test_the_committed_and_the_full_design_are_what_the_report_says_and_every_condition_composes():
    from pipeline.reporting.study import designs_text
    from pipeline.studies.spec import FULL, SPEC, compose_condition, designs, read_spec

    spec = read_spec(SPEC)
    d = designs(spec, SPEC)
    five = ["bc", "dagger", "hgdagger", "ensembledagger", "thriftydagger"]
    assert (d["this"]["design"], d["this"]["factorial"], d["this"]["extra"], d["this"]["methods"]) == ("half", 16, 6, five)
    # the main job's own condition and its ideal-expert twin: the main job's config at the study's seeds
    extra = {c["name"]: c for c in study.conditions(spec) if not c.get("levels")}
    main, ideal = (compose_condition(extra[n], spec["seeds"]) for n in ("main", "main-ideal"))
    job = C.compose([f"protocol.seeds=[{','.join(map(str, spec['seeds']))}]"])
    science = lambda cfg: {k: v for k, v in C.flatten(cfg).items() if not k.startswith("tracking.")}  # noqa: E731
    assert science(main) == science(job)  # the study logs to MLflow itself: its conditions' own tracking is off
    assert list(main.protocol.methods) == five and ideal.expert.human != main.expert.human
    full = d["full"]
    assert (full["design"], full["factorial"], full["extra"], full["seeds"], full["methods"]) == \
        ("full", 32, 4, list(range(1, 11)), five)
    assert "lane_width" in full["factors"] and len(full["factors"]) == 5
    text = designs_text(d)
    assert "the half fraction 2^(5−1) = 16 conditions" in text and "the full 2^5 = 32 conditions" in text
    assert "training seeds 1–3" in text and "training seeds 1–10" in text
    conds = study.conditions(read_spec(FULL))  # every level's overrides compose: all first, all second levels, an R5
    first, second, r5 = (compose_condition(conds[i], [1]) for i in (0, 31, -1))
    assert (first.env.lane_width, second.env.lane_width, second.env.obstacle_spacing) == (3.0, 3.7, 22.0)
    assert list(second.protocol.methods) == five and list(r5.protocol.methods) == ["dagger"]


@pytest.mark.parametrize(("text", "named"), [
    ("seeds: 5", r"`seeds` must list at least one training seed \(whole numbers >= 0\), got 5$"),
    ("seeds: [1, true]", r"`seeds` must list .*, got \[1, True\]$"),
    ("seeds: []", r"`seeds` must list"),
    ("seeds: [1]\nfactors: [a, b]", r"`factors` must be a mapping, got list$"),
    ("seeds: [1]\nextra: {a: 1}", r"`extra` must be a list, got dict$"),
    ("- 1\n- 2", r"expected a mapping with `seeds` and `factors`$"),
    ("seeds: [1", r"not valid YAML"),
])
def test_a_malformed_study_spec_is_refused_naming_the_file_and_key(tmp_path, text, named):
    from pipeline.studies.spec import read_spec

    path = tmp_path / "spec.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"^study spec {re.escape(str(path))}: {named}"):
        read_spec(path)


def test_a_committed_condition_beside_its_done_file_counts_as_finished(tmp_path):
    """A condition committed as it finished keeps results.json beside done.json (no report/ folder): at
    today's fingerprint --status calls it done and a run takes it as finished, not recomputed."""
    path = spec(tmp_path)
    doc = read_spec(path)
    cond = study.conditions(doc)[0]
    cfg = compose_condition(cond, doc["seeds"])
    folder = tmp_path / "out" / cond["name"]
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(json.dumps({"methods": {}, "seeds": [1]}))
    (folder / "done.json").write_text(json.dumps({"name": cond["name"], "fingerprint": study_units.fingerprint(cfg, cond)}))
    assert study_units.state(cond, cfg, tmp_path / "out") == "done"
    assert study_units.finished(study_units.Unit(cond, cfg, tmp_path / "out")) == {"methods": {}, "seeds": [1]}


def test_a_study_of_only_its_main_conditions_shows_them_beside_the_main_job(tmp_path):
    from pipeline.reporting.study import study_section

    final = {k: {"per_seed": [0.5]} for k in ("collision_rate", "departure_rate", "progress")}
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"seeds": [1], "conditions": [{"name": "main", "methods": {"bc": {"final": final}}},
                                                             {"name": "main-ideal", "methods": {}}]}))
    lines = study_section(path, {"seeds": [1, 2], "methods": {"bc": {"final": final}}})
    assert "no factorial condition yet* (it holds main, main-ideal)" in lines[0]
    assert any("identical in every figure" in line for line in lines)
