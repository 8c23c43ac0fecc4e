"""The pipeline: config composition and validation, stages on tiny data, atomic writes,
DVC end to end, Hydra multirun with MLflow, an unreachable tracking store."""

from __future__ import annotations

import itertools
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import yaml

from hgd.errors import ConfigError, DataError
from pipeline import config as C
from pipeline.artifacts import Layout, MissingArtifact, write_bytes
from pipeline.common import StageContext
from pipeline.job import run_job
from pipeline.params import params_document
from pipeline.tracking import Tracker

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ["protocol=smoke", "eval=smoke", "tracking.enabled=false"]
ENV = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", "PYTHONUNBUFFERED": "1"}


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (C.CONF_DIR / group).glob("*.yaml"))


# -- configuration -------------------------------------------------------------------
def test_every_group_combination_composes_and_validates():
    groups = ["env", "expert", "novice", "method", "schedule", "protocol", "eval", "tracking"]
    choices = [options(g) for g in groups]
    assert options("method") == ["bc", "dagger", "hgdagger"]
    assert options("schedule") == ["constant", "exponential", "linear"]
    assert {"paper", "smoke"} <= set(options("protocol")) and {"paper", "smoke"} <= set(options("eval"))
    assert {"local", "server"} <= set(options("tracking")) and {"human", "ideal"} <= set(options("expert"))
    for combo in itertools.product(*choices):
        cfg = C.compose([f"{g}={o}" for g, o in zip(groups, combo)])
        assert cfg.method.name == combo[groups.index("method")]
        assert C.method_setup(cfg).schedule(1) == pytest.approx({"constant": 0.5}.get(cfg.schedule.kind, 0.85))


def test_expert_presets_in_conf_match_the_library():
    from hgd.experts.human import HUMAN_PRESETS

    for preset in ("human", "ideal"):
        cfg = C.compose([f"expert={preset}"])
        assert C.expert_setup(cfg).human_config() == HUMAN_PRESETS[preset]


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("+env.lane_widht=3", "lane_widht"),
        ("env.lane_width=wide", "env.lane_width"),
        ("env.lane_width=-1", "lane_width"),
        ("schedule.initial=1.5", "schedule.initial"),
        ("protocol.labels_per_epoch=-5", "protocol.labels_per_epoch"),
        ("novice.members=0", "members"),
        ("+protocol.epoch=3", "epoch"),
    ],
)
def test_bad_config_stops_at_start_naming_the_key(override, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        C.compose([override])


def test_unknown_method_is_refused():
    with pytest.raises(ConfigError, match="method/ddagger"):
        C.compose(["method=ddagger"])
    with pytest.raises(ConfigError, match="protocol"):
        C.compose(["protocol=nope"])
    with pytest.raises(ConfigError, match="unknown method 'ddagger'"):
        C.validate(_with(C.compose(), "method.name", "ddagger"))


def _with(cfg, key, value):
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(cfg)
    section, field = key.split(".")
    cfg[section][field] = value
    return OmegaConf.create(cfg)


def test_committed_params_yaml_is_the_composition_of_conf():
    committed = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert committed == params_document(C.compose())
    assert committed["methods"]["dagger"]["schedule"]["kind"] == "exponential"
    assert "schedule" not in committed and "schedule" not in committed["methods"]["bc"]
    assert list(committed["chain"]) == [f"{m}-{i}" for m in ("bc", "dagger", "hgdagger") for i in range(1, 6)]


def test_load_params_reads_overrides_and_refuses_typos(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params_document(C.compose(SMOKE))))
    assert C.load_params(path, ["seed=7"]).seed == 7
    with pytest.raises(ConfigError, match="sede"):
        C.load_params(path, ["sede=7"])
    with pytest.raises(ConfigError, match="not found"):
        C.load_params(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="stale"):
        C.load_params(path, ["protocol.epochs=3"])


# -- stages on tiny data ---------------------------------------------------------------
@pytest.fixture(scope="module")
def smoke_job(tmp_path_factory):
    """Every stage of HG-DAgger on the smoke protocol, in process."""
    root = tmp_path_factory.mktemp("job")
    cfg = C.compose([*SMOKE, "method=hgdagger"])
    results = run_job(cfg, root, Tracker("sqlite:///unused.db", "x", enabled=False), None, show_progress=False)
    return cfg, root, results


def test_stages_write_every_artifact(smoke_job):
    cfg, root, results = smoke_job
    layout = Layout(root)
    for path in (layout.dataset(None, 0), layout.novice(None, 0), layout.rollout("hgdagger", 2),
                 layout.dataset("hgdagger", 2), layout.novice("hgdagger", 2), layout.threshold(),
                 layout.risk_dir / "safety.json", layout.compare, layout.report_dir / "report.md"):
        assert path.exists(), path
    assert results["seed"]["labels"] == cfg.protocol.seed_labels
    assert results["aggregate-hgdagger-2"]["labels"] == cfg.protocol.seed_labels + sum(
        results[f"rollout-hgdagger-{i}"]["labels"] for i in (1, 2))
    assert not list(root.rglob("*.tmp")), "no temporary files left behind"


def test_results_json_has_the_documented_schema(smoke_job):
    _, root, _ = smoke_job
    results = json.loads((root / "report" / "results.json").read_text())
    curve = results["methods"]["hgdagger"]["learning_curve"]
    assert len(curve) == 3 and set(curve[0]) == {"labels", "collision_rate", "departure_rate", "collision_rate_se",
                                                 "departure_rate_se"}
    assert [p["labels"] for p in curve] == sorted(p["labels"] for p in curve)
    assert set(results["methods"]["hgdagger"]["final"]) >= {"collisions", "collision_rate", "departures",
                                                            "departure_rate", "bhattacharyya"}
    for group in ("inside", "outside"):
        assert set(results["safety"][group]) == {"n", "collision_rate", "departure_rate", "departure_duration_s"}
    assert set(results["classification"]) == {"thresholds", "micro_f1", "macro_f1", "balanced_accuracy", "free_f1",
                                              "occupied_f1", "best_threshold"}
    assert results["classification"]["best_threshold"] in results["classification"]["thresholds"]
    assert results["tau"] > 0 and results["seeds"]["seed"] == 1 and len(results["git_commit"]) >= 7
    report = (root / "report" / "report.md").read_text()
    for heading in ("Table II", "Figs. 3 and 4", "Table I", "Fig. 7", "Fig. 8"):
        assert heading in report
    assert all((root / "report" / name).exists() for name in ("learning_curves.png", "risk_maps.png", "classification.png"))


def test_same_config_and_seed_give_the_same_datasets_and_metrics(smoke_job, tmp_path):
    cfg, root, results = smoke_job
    again = run_job(cfg, tmp_path, Tracker("sqlite:///unused.db", "x", enabled=False), None, show_progress=False)
    for sid in ("seed", "rollout-hgdagger-1", "aggregate-hgdagger-2", "threshold"):
        assert {k: v for k, v in again[sid].items() if "time" not in k} == \
            {k: v for k, v in results[sid].items() if "time" not in k}
    layout, other = Layout(root), Layout(tmp_path)
    for path in (layout.dataset("hgdagger", 2), layout.novice("hgdagger", 2)):
        assert path.read_bytes() == other.root.joinpath(path.relative_to(root)).read_bytes()
    assert json.loads((root / "report" / "results.json").read_text())["methods"] == \
        json.loads((tmp_path / "report" / "results.json").read_text())["methods"]


def _ctx(root: Path, overrides=()) -> StageContext:
    cfg = C.compose([*SMOKE, *overrides])
    return StageContext(cfg, Layout(root), Tracker("sqlite:///unused.db", "x", enabled=False), None, show_progress=False)


def test_a_stage_without_its_upstream_artifact_says_which_stage_to_run(tmp_path):
    from pipeline import aggregate, rollout, threshold, train

    with pytest.raises(MissingArtifact, match="run the train"):
        rollout.run(_ctx(tmp_path), method="dagger", epoch=1)
    with pytest.raises(MissingArtifact, match="run the seed"):
        train.run(_ctx(tmp_path), epoch=0)
    with pytest.raises(MissingArtifact, match="run the seed"):
        aggregate.run(_ctx(tmp_path), method="bc", epoch=1)
    with pytest.raises(MissingArtifact, match="run the rollout"):
        threshold.run(_ctx(tmp_path))


def test_truncated_or_foreign_json_and_npz_artifacts_are_refused_by_name(smoke_job, tmp_path):
    from pipeline import risk

    _, root, _ = smoke_job
    layout = Layout(tmp_path)
    shutil.copytree(root / "seed", tmp_path / "seed")
    shutil.copytree(root / "hgdagger", tmp_path / "hgdagger")
    for broken in (b'{"tau": 0.1', b'{"taux": 0.1}'):
        write_bytes(layout.threshold(), broken)
        with pytest.raises(DataError, match="tau.json"):
            risk.run(_ctx(tmp_path))
    from pipeline.artifacts import read_drives

    data = (root / "eval" / "hgdagger" / "drives.npz").read_bytes()
    write_bytes(tmp_path / "drives.npz", data[: len(data) // 2])
    with pytest.raises(DataError, match="drives.npz"):
        read_drives(tmp_path / "drives.npz", C.world(_ctx(tmp_path).cfg), "evaluate")


def test_artifacts_get_the_usual_file_mode(tmp_path):
    path = tmp_path / "a.json"
    write_bytes(path, b"{}")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_truncated_or_corrupted_dataset_is_refused_not_half_read(smoke_job, tmp_path):
    from pipeline import train

    _, root, _ = smoke_job
    data = Layout(root).dataset(None, 0).read_bytes()
    target = Layout(tmp_path).dataset(None, 0)
    for broken in (data[: len(data) // 2], data[:-10], data[:5000] + bytes([data[5000] ^ 0xFF]) + data[5001:]):
        write_bytes(target, broken)
        with pytest.raises(DataError, match="dataset.npz"):
            train.run(_ctx(tmp_path), epoch=0)


def test_an_interrupted_write_leaves_the_previous_artifact(tmp_path, monkeypatch):
    path = tmp_path / "a" / "artifact.bin"
    write_bytes(path, b"previous result")

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        write_bytes(path, b"new result")
    assert path.read_bytes() == b"previous result"
    assert [p.name for p in path.parent.iterdir()] == ["artifact.bin"]


def test_an_unreachable_tracking_store_warns_once_and_the_pipeline_completes(tmp_path):
    cfg = C.compose(["protocol=smoke", "eval=smoke", "method=bc"])
    tracker = Tracker("http://127.0.0.1:9", "hgd", enabled=True)  # nothing listens on port 9
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_id = tracker.start_run("job")
        results = run_job(cfg, tmp_path, tracker, run_id, show_progress=False)
    unavailable = [w for w in caught if "unavailable" in str(w.message)]
    assert len(unavailable) == 1 and not tracker.enabled
    assert (tmp_path / "metrics" / "report.json").exists() and results["evaluate-bc"]["final"]


# -- command lines -----------------------------------------------------------------------
def test_stage_command_line_reports_bad_input_clearly():
    run = subprocess.run([sys.executable, "-m", "pipeline.rollout", "method=bc"], cwd=ROOT, env=ENV,
                         capture_output=True, text=True)
    assert run.returncode == 2 and "needs epoch=..." in run.stderr
    run = subprocess.run([sys.executable, "-m", "pipeline.params", "protocol=smoke", "schedule.decay=2"], cwd=ROOT,
                         env=ENV, capture_output=True, text=True)
    assert run.returncode == 2 and "schedule.decay" in run.stderr
    for args, named in ((["method=bc", "epoch=x"], "epoch must be"), (["method=bc", "epoch=0"], "epochs start at 1"),
                        (["method=bc", "epoch=1", "seed=-1"], "seed must be")):
        run = subprocess.run([sys.executable, "-m", "pipeline.rollout", *args], cwd=ROOT, env=ENV,
                             capture_output=True, text=True)
        assert run.returncode == 2 and named in run.stderr and "Traceback" not in run.stderr, run.stderr


def _repo_copy(dest: Path) -> Path:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        if name.startswith("outputs/") and not name.endswith(".gitignore"):
            continue
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    (dest / "dvc.lock").unlink(missing_ok=True)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)
    return dest


def _dvc(repo: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=repo, env=ENV, capture_output=True, text=True)


@pytest.mark.slow
def test_dvc_repro_runs_the_smoke_protocol_and_reruns_only_what_changed(tmp_path):
    repo = _repo_copy(tmp_path)
    subprocess.run([sys.executable, "-m", "pipeline.params", *SMOKE], cwd=repo, env=ENV, check=True, capture_output=True)

    # a stage killed mid-run leaves nothing half-written, and rerunning completes it
    seed = subprocess.Popen([sys.executable, "-m", "pipeline.seed", "protocol.seed_labels=200000",
                             "protocol.max_seed_steps=200000"], cwd=repo, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(4)
    seed.send_signal(signal.SIGKILL)
    seed.wait()
    assert not (repo / "outputs" / "seed" / "dataset.npz").exists()

    first = _dvc(repo, "repro")
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    for name in ("report/report.md", "report/results.json", "threshold/tau.json", "eval/risk/safety.json"):
        assert (repo / "outputs" / name).exists(), name
    assert not list((repo / "outputs").rglob("*.tmp"))

    second = _dvc(repo, "repro")
    assert second.returncode == 0 and "Running stage" not in second.stdout

    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["methods"]["dagger"]["schedule"]["decay"] = 0.5
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    third = _dvc(repo, "repro")
    assert third.returncode == 0, third.stderr[-3000:]
    ran = {line.split("'")[1] for line in third.stdout.splitlines() if line.startswith("Running stage")}
    assert {"rollout@dagger-1", "rollout@dagger-2", "train@dagger-2", "evaluate@dagger"} <= ran
    assert not any(s.endswith(("@bc-1", "@bc-2", "@hgdagger-1", "@hgdagger-2")) for s in ran), ran
    assert not ({"seed", "train_initial", "threshold", "risk", "evaluate@bc", "evaluate@hgdagger"} & ran), ran


@pytest.mark.slow
def test_two_parallel_sweep_jobs_lose_no_run_and_no_metric(tmp_path):
    db = tmp_path / "mlflow.db"
    run = subprocess.run(
        [sys.executable, "-m", "pipeline.sweep", "-m", "method=bc,dagger", "seed=1", "protocol=smoke", "eval=smoke",
         f"tracking.uri=sqlite:///{db}", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "Sweep summary" in run.stdout and "| method=bc |" in run.stdout and "| method=dagger |" in run.stdout
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert set(summary["final"]) == {"method=bc", "method=dagger"}
    assert len(summary["learning_curves"]["method=bc"]) == 3  # N_1 .. N_3 of the smoke protocol
    assert (tmp_path / "sweep" / "learning_curves.png").exists()
    jobs = sorted((tmp_path / "sweep").glob("*/job_result.json"))
    assert [json.loads(p.read_text())["method"] for p in jobs] == ["bc", "dagger"]
    with sqlite3.connect(db) as con:
        runs = dict(con.execute("select run_uuid, name from runs"))
        parents = dict(con.execute("select run_uuid, value from tags where key = 'mlflow.parentRunId'"))
        keys = {(r, k) for r, k in con.execute("select run_uuid, key from metrics")}
        curve_steps = [s for (s,) in con.execute("select step from metrics where key like '%curve.%collision_rate'")]
    sweep_runs = [r for r, name in runs.items() if name.startswith("sweep")]
    job_runs = [r for r in runs if parents.get(r) in sweep_runs]
    assert len(sweep_runs) == 1 and len(job_runs) == 2
    for job in job_runs:
        job_keys = {k for r, k in keys if r == job}
        assert any(k.startswith("seed/") for k in job_keys) and any(k.startswith("report/") for k in job_keys)
        assert any(k.startswith("evaluate-") and k.endswith("final.collision_rate") for k in job_keys)
    assert 300 in curve_steps, "learning curves are logged with step = expert labels"
