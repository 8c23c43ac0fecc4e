"""MLflow details, against a temporary SQLite store and hand-made results: each claim tagged with its
verdict word, child runs with params and provenance, curves named by their step (expert labels), a
config hash that leaves out where it is logged, and a sweep job's run as long as the job."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from conftest import store_runs
from hgd.errors import DataError
from pipeline.base import config as C
from pipeline import sweep
from pipeline.base.layout import Layout
from pipeline.tracking.provenance import config_sha256, git_commit
from pipeline.track import track
from pipeline.tracking.tracker import Tracker


def _summary(*per_seed: float) -> dict:
    return {"mean": sum(per_seed) / len(per_seed), "ci": None, "per_seed": list(per_seed), "n": len(per_seed)}


def write_results(root: Path, *, methods=("bc",), claims=None, commit="abc", config_hash="f00") -> None:
    """A report folder of two seeds: each method's final collision rate 0.5 and 0.25, its learning curve
    at 300 and 600 labels (collision rate 0.4 then 0.2), and report.md."""
    curve = [{"labels": 300, "collision_rate": 0.4}, {"labels": 600, "collision_rate": 0.2}]
    data = {"final": {"collision_rate": _summary(0.5, 0.25)}, "learning_curves": [curve, curve]}
    results = {"seeds": [1, 2], "methods": {m: data for m in methods}, "claims": claims or {},
               "git_commit": commit, "config_sha256": config_hash}
    (root / "report").mkdir(parents=True, exist_ok=True)
    (root / "report" / "results.json").write_text(json.dumps(results))
    (root / "report" / "report.md").write_text("# report\n")


def test_track_tags_verdict_words_and_gives_each_seed_run_its_params_provenance_and_labelled_curves(tmp_path, mlflow_db):
    claims = {"R1": {"verdict": "undecided", "holds": None}, "R2": {"verdict": "equivalent", "holds": None},
              "R3": {"verdict": "holds", "holds": True}, "R4": {"verdict": "fails", "holds": False}}
    write_results(tmp_path, methods=("bc", "dagger"), claims=claims)
    cfg = OmegaConf.create({"seed": None, "method": {"name": "hgdagger"}, "protocol": {"epochs": 0},
                            "methods": {"bc": {"name": "bc"}, "dagger": {"name": "dagger", "schedule": {"decay": 0.5}}},
                            "tracking": {"uri": "sqlite:///elsewhere.db"}})
    parent = track(cfg, Layout(tmp_path), Tracker(f"sqlite:///{mlflow_db}", "hgd"), name="dvc repro", tags={})
    runs = store_runs(mlflow_db)
    assert {k: v for k, v in runs[parent]["tags"].items() if k.startswith("claim.")} == {
        "claim.R1": "undecided", "claim.R2": "equivalent", "claim.R3": "holds", "claim.R4": "fails"}
    children = {(r["tags"]["method"], r["tags"]["seed"]): r for r in runs.values()
                if r["tags"].get("mlflow.parentRunId") == parent}
    assert sorted(children) == [("bc", "1"), ("bc", "2"), ("dagger", "1"), ("dagger", "2")]
    for (method, seed), run in children.items():
        assert run["tags"]["git_commit"] == "abc" and run["tags"]["config_sha256"] == "f00"
        assert run["metrics"]["curve/collision_rate_by_labels"] == [(300, 0.4), (600, 0.2)]
        assert run["metrics"]["final/collision_rate"] == [(0, 0.5 if seed == "1" else 0.25)]
        assert not any(k.startswith("curve/") and not k.endswith("_by_labels") for k in run["metrics"])
    # the method's own settings and the shared ones; not the other method's, the sweep's choice or the store
    assert children[("dagger", "1")]["params"] == {"protocol.epochs": "0", "methods.dagger.name": "dagger",
                                                   "methods.dagger.schedule.decay": "0.5"}
    assert children[("bc", "2")]["params"] == {"protocol.epochs": "0", "methods.bc.name": "bc"}


def test_the_config_hash_leaves_out_where_the_results_are_logged():
    one = OmegaConf.create({"protocol": {"epochs": 3}, "tracking": {"uri": "sqlite:///a.db", "experiment": "hgd"}})
    other = OmegaConf.create({"protocol": {"epochs": 3}, "tracking": {"uri": "http://host:5000", "experiment": "x"}})
    assert config_sha256(one) == config_sha256(other) == hashlib.sha256(b"protocol:\n  epochs: 3\n").hexdigest()
    assert config_sha256(OmegaConf.create({"protocol": {"epochs": 4}})) != config_sha256(one)


def test_the_science_hash_is_the_hgd_sources_and_nothing_else(tmp_path, monkeypatch):
    from pipeline.tracking import provenance

    (tmp_path / "hgd" / "sub").mkdir(parents=True)
    (tmp_path / "hgd" / "a.py").write_bytes(b"x = 1\n")
    (tmp_path / "hgd" / "sub" / "b.py").write_bytes(b"y = 2\n")
    (tmp_path / "pipeline").mkdir()
    monkeypatch.setattr(provenance, "ROOT", tmp_path)
    digest = provenance.science_sha256.__wrapped__  # uncached: each call reads the tree
    expected = hashlib.sha256(b"hgd/a.py\0x = 1\n" + b"hgd/sub/b.py\0y = 2\n").hexdigest()
    assert digest() == expected
    (tmp_path / "pipeline" / "glue.py").write_text("z = 3\n")  # the glue, a note: not the science
    (tmp_path / "hgd" / "README.md").write_text("notes")
    assert digest() == expected
    (tmp_path / "hgd" / "a.py").write_bytes(b"x = 2\n")
    assert digest() != expected


@pytest.fixture
def job_cfg(mlflow_db):
    return C.compose(["protocol=smoke", "eval=smoke", "method=bc", "protocol.seeds=[1]", f"tracking.uri=sqlite:///{mlflow_db}"])


def test_a_sweep_jobs_run_starts_with_the_job_and_ends_with_it(tmp_path, mlflow_db, job_cfg, monkeypatch):
    monkeypatch.delenv(sweep.PARENT_ENV, raising=False)
    seen = {}

    def slow_job(cfg, root, *, show_progress):  # 1.5 s of "work", then the report the job's run logs
        started = json.loads((root / "job_started.json").read_text())
        seen["during"] = store_runs(mlflow_db)[started["run_id"]]["status"]
        time.sleep(1.5)
        write_results(root, commit=git_commit(), config_hash=config_sha256(cfg))
        return {"evaluate-bc": {"seed_1": {"final": {"collision_rate": 0.25}}}}

    monkeypatch.setattr(sweep, "run_job", slow_job)
    job_dir = tmp_path / "3"
    job_dir.mkdir()
    assert sweep.run_sweep_job(job_cfg, job_dir, 3, ["method=bc"], multirun=True) == 0.25
    (run,) = [r for r in store_runs(mlflow_db).values() if r["name"] == "job 3: method=bc"]
    assert seen["during"] == "RUNNING" and run["status"] == "FINISHED"
    assert run["end"] - run["start"] >= 1500, "the run lasts as long as the job"
    assert run["tags"]["job"] == "3" and run["tags"]["config_sha256"] == config_sha256(job_cfg)
    assert run["params"]["protocol.seeds"] == "[1]" and run["params"]["tracking.uri"] == f"sqlite:///{mlflow_db}"


def test_a_sweep_job_that_fails_ends_its_run_failed_and_names_itself(tmp_path, mlflow_db, job_cfg, monkeypatch, capsys):
    monkeypatch.delenv(sweep.PARENT_ENV, raising=False)

    def broken_job(cfg, root, *, show_progress):
        raise DataError("outputs/x.json: truncated")

    monkeypatch.setattr(sweep, "run_job", broken_job)
    with pytest.raises(SystemExit) as exit_:
        sweep.run_sweep_job(job_cfg, tmp_path, 4, ["method=bc", "eval.tau_multiple=3"], multirun=True)
    assert exit_.value.code == 2
    err = capsys.readouterr().err  # (after MLflow's lines creating the store)
    assert err.splitlines()[-1] == "error: job 4 (method=bc eval.tau_multiple=3): outputs/x.json: truncated"
    assert "Traceback" not in err
    (run,) = store_runs(mlflow_db).values()
    assert run["status"] == "FAILED" and run["tags"]["error"] == "DataError: outputs/x.json: truncated"
