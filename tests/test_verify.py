"""python -m pipeline.verify: a rerun's locks against a revision's committed ones, on hand-made pairs."""

from __future__ import annotations

import json
import subprocess

import yaml

from pipeline.verify import compare_figures, compare_locks, compare_reference, reference, report, verify


def _lock(**outs: str) -> dict:
    """A dvc.lock with one stage per output: {stage: {outs: [{path, md5}]}}."""
    return {"schema": "2.0", "stages": {f"make-{p}": {"cmd": "x", "outs": [{"path": p, "md5": m, "hash": "md5"}]}
                                        for p, m in outs.items()}}


def test_identical_locks_differing_outputs_and_missing_ones():
    committed = {"dvc.lock": _lock(a="1", b="2.dir"), "pipeline/dags/bc/dvc.lock": _lock(c="3")}
    assert compare_locks(committed, committed) == {"identical": 3, "differing": []}
    here = {"dvc.lock": _lock(a="1", b="9.dir"), "pipeline/dags/bc/dvc.lock": None}
    out = compare_locks(committed, here)
    assert out["identical"] == 1
    assert out["differing"] == [("make-b", "b", "md5 9.dir here, 2.dir committed"),
                                ("make-c", "c", "not made here (its stage did not run, or is gone)")]


def test_the_trackings_run_record_new_on_every_run_is_not_a_difference():
    committed = {"dvc.lock": _lock(**{"outputs/tracking/run.json": "1", "outputs/report": "2.dir"})}
    here = {"dvc.lock": _lock(**{"outputs/tracking/run.json": "7", "outputs/report": "2.dir"})}
    assert compare_locks(committed, here) == {"identical": 1, "differing": []}


def test_a_figure_outside_its_committed_interval_is_named():
    committed = {"methods": {"bc": {"final": {"collision_rate": {"mean": 2.0, "ci": [1.0, 3.0]},
                                              "progress": {"mean": 0.5, "ci": [0.4, 0.6]}}}}}
    here = {"methods": {"bc": {"final": {"collision_rate": {"mean": 2.5, "ci": [1.2, 3.8]},
                                         "progress": {"mean": 0.7, "ci": [0.6, 0.8]}}}}}
    figures = compare_figures(committed, here)
    assert [(f["path"], f["within"]) for f in figures] == [("methods.bc.final.collision_rate", True),
                                                          ("methods.bc.final.progress", False)]
    assert compare_figures(committed, committed) == []
    text = report({"identical": 4, "differing": []}, figures, "HEAD")
    assert "2 figures differ, 1 of them within the committed 95 % interval" in text and "(outside)" in text


def test_verify_reads_the_revisions_locks_from_git_and_exits_by_the_result(tmp_path):
    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    git("config", "user.email", "t@t")
    git("config", "user.name", "t")
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    (tmp_path / "dvc.lock").write_text(yaml.safe_dump(_lock(a="1")))
    (tmp_path / "outputs" / "report").mkdir(parents=True)
    results = {"x": {"mean": 1.0, "ci": [0.5, 1.5]}}
    (tmp_path / "outputs" / "report" / "results.json").write_text(json.dumps(results))
    git("add", "-A")
    git("commit", "-q", "-m", "run")
    assert verify("HEAD", tmp_path) == ({"identical": 1, "differing": []}, [])
    (tmp_path / "dvc.lock").write_text(yaml.safe_dump(_lock(a="2")))
    (tmp_path / "outputs" / "report" / "results.json").write_text(json.dumps({"x": {"mean": 2.0, "ci": [1.5, 2.5]}}))
    locks, figures = verify("HEAD", tmp_path)
    assert locks["differing"] == [("make-a", "a", "md5 2 here, 1 committed")]
    assert figures[0]["within"] is False


def test_a_reference_names_the_first_output_that_differs_and_its_stage(tmp_path):
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    lock = _lock(**{"outputs/seed/datasets": "1.dir", "outputs/report": "9.dir", "outputs/eval/bc": "2.dir"})
    (tmp_path / "dvc.lock").write_text(yaml.safe_dump(lock))
    (tmp_path / "outputs" / "report").mkdir(parents=True)
    (tmp_path / "outputs" / "report" / "results.json").write_text(json.dumps({"git_commit": "abc", "x": 1}))
    ref = reference(tmp_path)
    # the report's folder carries the commit: only results.json enters, without its git_commit and hgd_sha256
    assert set(ref) == {"outputs/seed/datasets", "outputs/eval/bc", "outputs/report/results.json without provenance"}
    (tmp_path / "outputs" / "report" / "results.json").write_text(json.dumps({"git_commit": "def", "x": 1}))
    assert reference(tmp_path) == ref  # another commit, the same results
    results = {"git_commit": "def", "hgd_sha256": "0f", "x": 1}
    (tmp_path / "outputs" / "report" / "results.json").write_text(json.dumps(results))
    assert reference(tmp_path) == ref  # and its hgd sources' hash is provenance too
    (tmp_path / "outputs" / "report" / "results.json").write_text(json.dumps({**results, "x": 2}))
    assert reference(tmp_path) != ref
    stages = {"outputs/eval/bc": "make-outputs/eval/bc"}
    assert compare_reference(ref, ref, stages) == []
    assert compare_reference(ref, {**ref, "outputs/eval/bc": "3.dir"}, stages) == [
        "make-outputs/eval/bc: outputs/eval/bc: 3.dir here, 2.dir in the reference"]
