"""The report's number-bearing sentences state what results.json and study.json hold (hand-made dicts)."""

from __future__ import annotations

import json

from omegaconf import OmegaConf

from hgd.evaluation.config import paper_results
from pipeline.reporting.render import _driving, _training
from pipeline.reporting.study import condition, provenance, study_section
from pipeline.reporting.beyond import robot_section
from pipeline.reporting.summary import best_sentence, first_screen, measured_line

CFG = OmegaConf.create({"eval": {"drive_s": 30.0, "final": {"samples": 5000, "layouts": 5}}})


def _summary(mean: float, starts: int) -> dict:
    return {"mean": mean, "ci": [mean / 2, mean * 2], "per_seed": [mean] * 3, "n": 3, "starts": starts}


def _results(starts: int = 100, paper_layouts: int = 5) -> dict:
    methods = {}
    for m, rate in (("bc", 4e-3), ("dagger", 2e-3), ("hgdagger", 1e-3)):
        final = {k: _summary(rate, starts) for k in ("collision_rate", "departure_rate", "bhattacharyya")}
        paper = {k: _summary(rate, paper_layouts) for k in ("collision_rate", "bhattacharyya")}
        methods[m] = {"final": final, "paper_drive": paper,
                      "training": {"labels": _summary(10.0, starts), "collisions": _summary(1.0, starts)}}
    return {"seeds": [1, 2, 3], "methods": methods, "git_commit": "abcdef1234567"}


def test_the_driving_section_and_the_best_sentence_state_the_test_starts_not_the_paper_drive():
    results = _results(starts=100, paper_layouts=5)
    text = "\n".join(_driving(results, paper_results(), CFG))
    assert "Each seed's final novice from 100 test starts (eval.final.starts)" in text
    assert "from 5 test starts" not in text and "5 fixed test layouts per seed" in text
    sentence = best_sentence(results)
    assert "(100 test starts per seed, mean over 3 seeds)" in sentence
    assert "Bhattacharyya distance to the human: HG-DAgger" in sentence  # on the same 100 starts
    # figures on different numbers of starts are not put under one count
    results["methods"]["bc"]["final"]["bhattacharyya"]["starts"] = 5
    assert "test starts per seed" not in best_sentence(results)


def test_the_study_section_states_its_own_commit_methods_factors_and_where_they_differ(tmp_path):
    conds = [{"name": f"c{i}", "git_commit": "1ac70be0286", "levels": {"eval_starts": e, "heading": h},
              "methods": {"bc": {}, "dagger": {}, "hgdagger": {}}, "claims": {"R1": {"verdict": "holds"}}}
             for i, (e, h) in enumerate((("nominal", "old"), ("random", "new")))]
    study = {"seeds": [1, 2, 3], "conditions": conds}
    path = tmp_path / "study.json"
    path.write_text(json.dumps(study))
    main = _results()
    main["methods"]["thriftydagger"] = main["methods"]["bc"]
    text = provenance(study, conds, path, main)
    assert "2 factorial conditions over training seeds 1, 2, 3, computed at commit 1ac70be" in text
    assert "for bc, dagger, hgdagger, over the factors eval_starts, heading" in text
    assert "It is not this report's science" in text and "this report's main job at abcdef1" in text
    assert text.endswith("It did not run thriftydagger, which this main job ran.")
    # the same commit and methods: no warning
    same = {**main, "git_commit": "1ac70be0286"}
    del same["methods"]["thriftydagger"]
    assert "not this report's science" not in provenance(study, conds, path, same)
    assert "| R1 | 2 | 0 | 0 |" in "\n".join(study_section(path, main))


def _study_with_main(main: dict, shift: float = 0.0) -> dict:
    """A one-condition study with the condition `main`: the main job's final figures at its seeds, shifted."""
    final = {m: {"final": {k: {"per_seed": [x + shift for x in v["per_seed"]]} for k, v in d["final"].items()}}
             for m, d in main["methods"].items()}
    return {"seeds": main["seeds"], "hgd_sha256": "ab" * 32,
            "conditions": [{"name": "c0", "git_commit": "1ac70be0286", "levels": {"eval_starts": "nominal"},
                            "methods": {"bc": {}, "dagger": {}, "hgdagger": {}}, "claims": {}},
                           {"name": "main", "git_commit": "1ac70be0286", "levels": {}, "methods": final, "claims": {}}]}


def test_the_study_section_says_whether_the_study_ran_the_main_jobs_science(tmp_path):
    main = {**_results(), "git_commit": "abcdef1234", "hgd_sha256": "ab" * 32}
    study = _study_with_main(main)
    conds, path = study["conditions"][:1], tmp_path / "study.json"
    text = provenance(study, conds, path, main)
    # another commit (only the glue changed), the same hgd sources and `main` reproduced: the same science
    assert "computed at commit 1ac70be (hgd sources sha256 abababababab)" in text
    assert ("It and this main job were computed by the same hgd sources, and its condition `main` gives the main "
            "job's per-seed figures (below); this report ran at commit abcdef1.") in text
    assert "not this report's science" not in text
    # the same sources, but `main` does not give the main job's figures: stage code or config differ
    shifted = provenance(_study_with_main(main, 1e-6), conds, path, main)
    assert ("**It is not this report's science:** its condition `main` does not give the main job's per-seed "
            "figures (below): other code or another config.") in shifted
    # the same sources and nothing to pair with: said to be unchecked, not called the same science
    alone = {**study, "conditions": conds}
    assert "the stage code and config are not in that hash, and no condition `main`" in provenance(alone, conds, path, main)
    other = provenance(study, conds, path, {**main, "hgd_sha256": "cd" * 32})
    assert "**It is not this report's science:** its hgd sources (sha256 abababababab) are not this main job's " \
           "(cdcdcdcdcdcd): it ran at commit 1ac70be, this report's main job at abcdef1" in other
    # a main job without the hash (a report made before it): the commits decide
    assert "it ran at commit 1ac70be, this report's main job at abcdef1" in provenance(
        study, conds, path, {k: v for k, v in main.items() if k != "hgd_sha256"})
    # the ideal twin: a condition carries the study's hash and whether `main` reproduces the main job
    path.write_text(json.dumps(study))
    twin = condition("main", path, main)
    assert twin["hgd_sha256"] == "ab" * 32 and twin["reproduces_main"] is True
    assert condition("main", path, {**main, "seeds": [4]})["reproduces_main"] is None
    assert condition("absent", path) is None and condition("main", tmp_path / "none.json") is None


def test_the_first_screen_states_the_assumption_and_the_ideal_experts_verdicts_when_the_study_has_them():
    claims = {k: {"statement": k, "sentence": k, "verdict": "holds", "holds": True, "numbers": {}}
              for k in ("R1", "R2", "R3", "R4", "final")}
    results = {**_results(), "claims": claims}
    without = "\n".join(first_screen(results, paper_results(), None))
    assert "over-correction applies only where that person labels without driving" in without
    assert "the committed study does not carry it yet" in without and "`ideal` expert |" not in without
    ideal = {"name": "main-ideal", "git_commit": "0123456789", "claims": {**claims, "R4": {"verdict": "fails"}}}
    screen = "\n".join(first_screen(results, paper_results(), None, ideal))
    assert screen.splitlines()[0].endswith("| verdict | verdict, `ideal` expert |")
    r4 = next(line for line in screen.splitlines() if line.startswith("| **R4**"))
    assert r4.endswith("| **holds** | fails |") and "at commit 0123456" in screen
    # the study's condition at another commit than the main job's (abcdef1): said, not called a twin
    assert "while the main job ran at abcdef1: it may differ in more than the expert" in screen
    same = "\n".join(first_screen({**results, "git_commit": "0123456789"}, paper_results(), None, ideal))
    assert "at commit 0123456, so it differs from the main job only in the expert" in same
    # with the hgd sources' hash on both sides: the sources and the study's `main` reproduced decide, not the commit
    hashed = {**results, "hgd_sha256": "ab" * 32}
    ideal = {**ideal, "hgd_sha256": "ab" * 32}
    twin = "\n".join(first_screen(hashed, paper_results(), None, {**ideal, "reproduces_main": True}))
    assert ("at commit 0123456, computed by the main job's hgd sources, and the study's `main` condition gives the "
            "main job's per-seed figures, so it differs from the main job only in the expert.") in twin
    for reproduced, said in ((False, "does not give the main job's per-seed figures"),
                             (None, "though no condition `main` of the study at its commit checks the stage code")):
        text = "\n".join(first_screen(hashed, paper_results(), None, {**ideal, "reproduces_main": reproduced}))
        assert said in text and "it may differ in more than the expert" in text
    # the study's `main` at another commit than `main-ideal` vouches for its own stage code only
    other = {**ideal, "reproduces_main": True, "human": {"git_commit": "fedcba9876", "claims": {}}}
    assert "it may differ in more than the expert" in "\n".join(first_screen(hashed, paper_results(), None, other))
    # other seeds than the main job's: said, and each cell carries the study's `main` (human) verdict at them
    human = {"git_commit": "0123456789", "claims": {**claims, "R2": {"verdict": "undecided"}}}
    seeded = {**ideal, "reproduces_main": True, "seeds": [1, 2], "human": human}
    text = "\n".join(first_screen(hashed, paper_results(), None, seeded))
    assert text.splitlines()[0].endswith("| verdict | verdict, `ideal` expert, seeds 1, 2 (the human at those seeds) |")
    assert next(line for line in text.splitlines() if line.startswith("| **R2**")).endswith("| **holds** | holds (undecided) |")
    assert ("so it differs from the main job in the expert and in its seeds: it ran seeds 1, 2, the main job 1–3, "
            "and a verdict can change with the seeds alone") in text
    apart = "\n".join(first_screen(hashed, paper_results(), None, {**ideal, "hgd_sha256": "cd" * 32}))
    assert "computed by other hgd sources than the main job's (at abcdef1): it may differ in more than the expert" \
           in apart


def test_the_first_screen_shows_every_part_r1_rests_on():
    diff = {"diff": {"mean": -2e-3, "ci": [-3e-3, -1e-3], "n": 3}}
    numbers = {rate: {"hgdagger-dagger": diff, "hgdagger-bc": diff} for rate in ("collision_rate", "departure_rate")}
    line = measured_line("R1", numbers)
    assert line.count("-2.0e-03 [-3.0e-03, -1.0e-03]") == 4 and "departures /m − DAgger" in line


def test_the_training_table_counts_a_critics_own_drives_in_a_row_of_their_own():
    results = _results()
    results["methods"]["thriftydagger"] = {"training": {"labels": _summary(10.0, 1), "collisions": _summary(1.0, 1),
                                                        "critic_drives": {"collisions": _summary(300.0, 1)}}}
    text = "\n".join(_training(results))
    row = next(line for line in text.splitlines() if "critic's novice-only drives" in line)
    assert row.startswith("| ThriftyDAgger: its critic's novice-only drives |") and "300" in row


def test_the_burden_table_gives_a_critics_drives_a_row_with_no_burden():
    results = _results()
    zero = _summary(0.0, 100)
    results["methods"]["thriftydagger"] = {
        "final": {"collision_rate": _summary(1e-2, 100)},
        "training": {"labels": _summary(10000.0, 100), "expert_share": _summary(0.3, 100),
                     "critic_drives": {"labels": zero, "expert_share": zero, "context_switches_per_km": zero}}}
    text = "\n".join(robot_section(results))
    row = next(line for line in text.splitlines() if "critic's drives" in line)
    assert row.startswith("| ThriftyDAgger: its critic's drives | – |") and row.count("0 [0, 0]") == 3
