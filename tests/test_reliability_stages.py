"""Reliability of the stages as a whole: a failed stage changes no artifact, its workers die with
it, a rerun removes what a killed run left, MLflow runs always end, YAML and JSON inputs are
bounded and checked (one test per class, on hand-made bad files)."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from conftest import store_runs, synthetic_records
from hgd.errors import ConfigError, DataError
from pipeline.base import config as C
from pipeline.runner import StageContext, run_guarded
from pipeline.base.json_readers import (read_compare, read_curve, read_fallback, read_final, read_results,
                                   read_stage_metrics, read_training)
from pipeline.base.layout import Layout
from pipeline.base.readers import read_json
from pipeline.tracking.tracker import Tracker
from pipeline.base.yaml_bounds import yaml_loader

ROOT = Path(__file__).resolve().parent.parent


def copy_stage(ctx: StageContext) -> dict:
    """A stage of two seeds' worth of work: reads this seed's D_BC, writes it as its 'novice'."""
    data = ctx.dataset(None, 0)
    time.sleep(0.3 if ctx.cfg.seed == 1 else 0.0)  # seed 2 is done (and written) before seed 1 fails
    from pipeline.base.atomic import write_bytes
    write_bytes(ctx.layout.novice(None, 0), data.to_bytes())
    return {"labels": data.n_labels}


def _snapshot(root: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p.relative_to(root)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_stage_with_one_seed_broken_writes_nothing_for_any_seed_and_a_rerun_removes_stale_temp_files(
        tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HGD_JOBS", "2")  # forked workers: seed 2 finishes while seed 1 fails
    layout = Layout(tmp_path)
    cfg = OmegaConf.create({"protocol": {"seeds": [1, 2]}, "env": {}})  # env: the world the observations are read in
    good = synthetic_records(20).to_bytes()
    for seed in (1, 2):
        view = layout.for_seed(seed)
        view.dataset(None, 0).parent.mkdir(parents=True, exist_ok=True)
        view.dataset(None, 0).write_bytes(good)
        view.novice(None, 0).parent.mkdir(parents=True, exist_ok=True)
        view.novice(None, 0).write_bytes(b"the old novice")
    layout.metrics("copy").parent.mkdir(parents=True, exist_ok=True)
    layout.metrics("copy").write_text('{"seed_1": {}, "seed_2": {}}\n')
    broken = layout.for_seed(1).dataset(None, 0)
    broken.write_bytes(good[: len(good) // 2])
    before = _snapshot(tmp_path)
    for jobs in ("2", "1"):  # in forked workers and in this process alike
        monkeypatch.setenv("HGD_JOBS", jobs)
        with pytest.raises(SystemExit) as exit_:
            run_guarded([("copy", copy_stage, {})], cfg, layout, show_progress=False)
        assert exit_.value.code == 2 and str(broken) in capsys.readouterr().err
        assert _snapshot(tmp_path) == before  # no seed's novice, no metrics, no temporary file

    # a kill -9 during a write left a hidden temporary file: the next run that writes there removes it
    broken.write_bytes(good)
    stale = layout.for_seed(2).novice(None, 0).parent / ".seed_2.safetensors.k9x.tmp"
    stale.write_bytes(b"half")
    run_guarded([("copy", copy_stage, {})], cfg, layout, show_progress=False)
    assert not stale.exists() and not list(tmp_path.rglob("*.tmp"))
    assert layout.for_seed(2).novice(None, 0).read_bytes() == good


KILL_SCRIPT = """
import os, sys, time
from omegaconf import OmegaConf
from pipeline.base.atomic import write_bytes
from pipeline.runner import run_guarded
from pipeline.base.layout import Layout

root = sys.argv[1]
os.makedirs(root, exist_ok=True)
def stage(ctx):
    (ctx.layout.root / f"pid_{ctx.cfg.seed}").write_text(str(os.getpid()))
    write_bytes(ctx.layout.root / "out" / f"seed_{ctx.cfg.seed}.txt", b"new")
    time.sleep(float(sys.argv[2]))
    return {}
os.environ["HGD_JOBS"] = "2"
run_guarded([("slow", stage, {})], OmegaConf.create({"protocol": {"seeds": [1, 2]}}), Layout(__import__("pathlib").Path(root)),
            show_progress=False)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (dead, not yet reaped by its init) is no live worker
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.slow(seconds=8)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_kill_9_of_a_stage_kills_its_workers_and_a_rerun_leaves_no_temporary_file(tmp_path):
    script = tmp_path / "stage.py"
    script.write_text(textwrap.dedent(KILL_SCRIPT))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "run"
    stage = subprocess.Popen([sys.executable, str(script), str(out), "30"], cwd=ROOT, env=env)
    deadline = time.monotonic() + 60
    while not all((out / f"pid_{s}").exists() for s in (1, 2)) or len(list((out / "out").glob(".*.tmp"))) < 2:
        assert time.monotonic() < deadline and stage.poll() is None
        time.sleep(0.1)
    workers = [int((out / f"pid_{s}").read_text()) for s in (1, 2)]
    stage.send_signal(signal.SIGKILL)
    stage.wait()
    deadline = time.monotonic() + 10
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(_alive, workers))
    assert not list((out / "out").glob("seed_*.txt"))  # nothing renamed into place after the stage died
    assert len(list((out / "out").glob(".*.tmp"))) == 2
    subprocess.run([sys.executable, str(script), str(out), "0"], cwd=ROOT, env=env, check=True)
    assert sorted(p.name for p in (out / "out").iterdir()) == ["seed_1.txt", "seed_2.txt"]


def _runs(db: Path) -> list[tuple[str, str]]:
    with sqlite3.connect(db) as con:
        return con.execute("select name, status from runs").fetchall()


@pytest.mark.parametrize(("feature", "value", "named"), [
    (2, 3e38, r"observation feature 'speed' is 3e\+38 at row 4, outside \[-10, 20\]"),
    (0, -9.5, r"observation feature 'y' is -9\.5 at row 4, outside \[-9, 9\]"),
])
def test_a_dataset_with_an_impossible_observation_is_refused_naming_the_file(tmp_path, feature, value, named):
    """Finite but impossible (a forged or corrupted file with valid checksums): refused when a stage reads it."""
    obs = np.zeros((10, 7), np.float32)
    obs[4, feature] = value
    ctx = StageContext(OmegaConf.create({"env": {}, "seed": 1}), Layout(tmp_path).for_seed(1), show_progress=False)
    path = ctx.layout.dataset(None, 0)
    path.parent.mkdir(parents=True)
    path.write_bytes(synthetic_records(10, obs=obs).to_bytes())
    with pytest.raises(DataError, match=rf"^{re.escape(str(path))}: {named}"):
        ctx.dataset(None, 0)
    obs[4, feature] = 9.0 if feature == 0 else 5.0  # off the road by 6 m, or half the top speed: possible
    path.write_bytes(synthetic_records(10, obs=obs).to_bytes())
    assert len(ctx.dataset(None, 0)) == 10


def test_a_failed_or_interrupted_track_ends_every_run(tmp_path, monkeypatch):
    from pipeline import track as T
    from pipeline.tracking.tracker import Tracker

    layout = Layout(tmp_path / "outputs")
    summary = {"mean": 0.1, "ci": None, "per_seed": [0.1], "n": 1}
    results = {"seeds": [1], "methods": {"dagger": {"final": {"collision_rate": summary},
                                                    "learning_curves": [[{"labels": 10, "progress": 0.5}]]}}}
    layout.report_dir.mkdir(parents=True)
    (layout.report_dir / "results.json").write_text(json.dumps(results))
    layout.metrics("train-0").parent.mkdir(parents=True)
    layout.metrics("train-0").write_text("[1, 2]")  # list-shaped: the nested run's reader refuses it
    cfg = OmegaConf.create({"protocol": {"epochs": 1}})
    db = tmp_path / "mlflow.db"
    tracker = Tracker(f"sqlite:///{db}", "reliability")
    with pytest.raises(DataError, match="train-0.json"):
        T.track(cfg, layout, tracker, name="failed", tags={})
    assert sorted(status for _, status in _runs(db)) == ["FAILED", "FAILED"]

    layout.metrics("train-0").write_text('{"seed_1": {"val_mse": 0.5}}')
    calls = []
    log = tracker.log_metric_series

    def interrupted_in_the_nested_run(run, points):  # the parent's headline logs first, then the nested run
        calls.append(run)
        if len(calls) == 2:
            raise KeyboardInterrupt
        log(run, points)

    monkeypatch.setattr(tracker, "log_metric_series", interrupted_in_the_nested_run)
    with pytest.raises(KeyboardInterrupt):
        T.track(cfg, layout, tracker, name="interrupted", tags={})
    assert "RUNNING" not in {status for _, status in _runs(db)}
    assert sorted(s for _, s in _runs(db))[:2] == ["FAILED", "FAILED"] and [s for _, s in _runs(db)].count("KILLED") == 2


def _bomb(levels: int = 9, width: int = 10) -> str:
    lines = ["a0: &a0 [" + ",".join(['"x"'] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * width) + "]" for i in range(1, levels)]
    return "methods: {}\n" + "\n".join(lines) + "\n"


def test_yaml_alias_bombs_and_huge_files_are_refused_fast_naming_the_file(tmp_path, capsys):
    from pipeline import study

    for name, text in (("bomb.yaml", _bomb()), ("huge.yaml", "methods: {}\nx: '" + "y" * (5 << 20) + "'\n")):
        path = tmp_path / name
        path.write_text(text)
        start = time.perf_counter()
        with pytest.raises(ConfigError, match=rf"{path}.*(alias|bytes)"):
            C.load_params(path)
        with pytest.raises(SystemExit) as exit_:
            study.main([f"spec={path}"])
        assert exit_.value.code == 2 and str(path) in capsys.readouterr().err
        assert time.perf_counter() - start < 5
    small = tmp_path / "small.yaml"  # a few aliases, as a hand-written file may hold, still load
    small.write_text(_bomb(levels=3, width=3))
    assert len(yaml_loader()(small.read_bytes()).get_single_data()["a2"]) == 3


SUMMARY = {"mean": 0.1, "ci": [0.0, 0.2], "per_seed": [0.1, 0.1], "n": 2}
READERS = {  # file name: (reader, a valid content)
    "results.json": (lambda p, m: read_results(p), {"seeds": [1], "methods": {"bc": {"final": {"progress": SUMMARY}}}}),
    "final.json": (read_final, {"collisions": 0, "collision_rate": 0.1, "progress": None}),
    "curve.json": (read_curve, [{"labels": 10, "collision_rate": 0.1}]),
    "training.json": (read_training, {"labels": 10, "expert_share": 0.1}),
    "compare.json": (read_compare, {"bc": {"bhattacharyya": 0.2}, "expert": {"collision_rate": 0.1}}),
    "fallback.json": (read_fallback, {"tau": 0.1, "tau_multiple": 1.0, "hold_s": 1.0,
                                      "curves": {"brake": [{"multiple": 1.0, "progress": 0.5}]},
                                      "at_multiple": {"brake": {"progress": 0.5}}}),
    "train-0.json": (read_stage_metrics, {"seed_1": {"val_mse": 0.5}}),
}
WRONG = {  # a wrong-typed entry of each
    "results.json": {"seeds": [1], "methods": {"bc": {"final": {"progress": "high"}}}},
    "final.json": {"collision_rate": "0.1"},
    "curve.json": [{"labels": "ten"}],
    "training.json": {"labels": [10]},
    "compare.json": {"bc": "far", "expert": {}},
    "fallback.json": {"tau": 0.1, "tau_multiple": 1.0, "hold_s": 1.0, "curves": {"brake": 3}, "at_multiple": {}},
    "train-0.json": {"seed_1": 0.5},
}


def test_every_reader_refuses_a_truncated_list_wrong_typed_nested_or_non_finite_file_naming_it(tmp_path, monkeypatch,
                                                                                             capsys):
    for name, (reader, valid) in READERS.items():
        path = tmp_path / name
        text = json.dumps(valid)
        path.write_text(text)
        assert reader(path, "x") == valid
        bad = {"truncated": text[: len(text) // 2], "list": "[]" if isinstance(valid, dict) else "{}",
               "wrong type": json.dumps(WRONG[name]), "nested": "[" * 200_000 + "]" * 200_000,
               "NaN token": text.replace("0.1", "NaN") if "0.1" in text else text.replace("0.5", "Infinity")}
        for case, content in bad.items():
            path.write_text(content)
            with pytest.raises(DataError, match=str(path)):
                reader(path, "x")
    nan_only = tmp_path / "final.json"  # one seed's evaluation with every rate NaN (written as null)
    nan_only.write_text(json.dumps({"collisions": 0, "collision_rate": None, "progress": None}))
    with pytest.raises(DataError, match="no finite figure"):
        read_final(nan_only, "x")
    with pytest.raises(DataError, match="nested too deeply"):
        (tmp_path / "deep.json").write_text("{\"a\":" * 200_000 + "1" + "}" * 200_000)
        read_json(tmp_path / "deep.json", "x", keys=("a",))

    from pipeline import headline  # the commands end with exit 2 and the file's name
    (tmp_path / "outputs" / "report").mkdir(parents=True)
    (tmp_path / "outputs" / "report" / "results.json").write_text("[]")
    monkeypatch.setattr(headline, "ROOT", tmp_path)
    with pytest.raises(SystemExit) as exit_:
        headline.main()
    assert exit_.value.code == 2 and "results.json: holds a list" in capsys.readouterr().err


def _sweep_launch(tmp_path: Path, db: Path, hydra_overrides: list[str] | None = None):
    """A launching process's view of a sweep in tmp_path/sweep: its tracker and parent run in the store db."""
    from pipeline.sweeps.guard import Launch

    tracker = Tracker(f"sqlite:///{db}", "hgd-sweep")
    config = OmegaConf.create({"hydra": {"overrides": {"hydra": hydra_overrides or []}}})
    return Launch(config, tmp_path / "sweep", tracker, tracker.start_run("sweep s", tags={"pipeline": "sweep"}))


def _started(launch, num: int, overrides: list[str], worker: str, run: str | None, *, finished: bool = False,
             at: float = 0.0) -> None:
    from pipeline.sweeps.guard import STARTED

    job_dir = launch.sweep_dir / str(num)
    job_dir.mkdir(parents=True)
    (job_dir / STARTED).write_text(json.dumps({"job": num, "overrides": overrides, "run_id": run, "worker": worker}))
    os.utime(job_dir / STARTED, (at, at))
    if finished:
        (job_dir / "job_result.json").write_text("{}")


def test_a_killed_workers_job_is_named_from_lokys_record_and_no_run_it_left_stays_running(tmp_path, mlflow_db):
    import logging

    from joblib.externals.loky.process_executor import TerminatedWorkerError

    from pipeline.sweeps.guard import describe

    launch = _sweep_launch(tmp_path, mlflow_db)
    tracker = launch.tracker
    runs = {n: tracker.start_run(f"job {n}", parent_run_id=launch.parent) for n in (0, 1, 2)}
    tracker.end_run(runs[2])  # job 2 ran first on worker 2 and finished; job 1 came next on it
    _started(launch, 0, ["method=bc"], "LokyProcess-1", runs[0], at=100.0)
    _started(launch, 2, ["method=hgdagger"], "LokyProcess-2", runs[2], finished=True, at=100.0)
    _started(launch, 1, ["method=dagger"], "LokyProcess-2", runs[1], at=200.0)
    loky = "A worker unexpectedly terminated. Workers that might have caused the breakage: {'LokyProcess-2': -9}"
    launch.deaths.filter(logging.LogRecord("multiprocessing", logging.DEBUG, "", 0, loky, None, None))
    line = describe(TerminatedWorkerError("... The exit codes of the workers are {SIGKILL(-9)}"), launch)
    assert line == ("job 1 (method=dagger) was killed (SIGKILL: its worker process died); 1 other running job(s) "
                    "stopped with it; the sweep stopped")
    launch.close("FAILED", line)
    status = {n: tracker.status(r) for n, r in runs.items()}
    assert status == {0: "KILLED", 1: "KILLED", 2: "FINISHED"} and tracker.status(launch.parent) == "FAILED"
    assert store_runs(mlflow_db)[launch.parent]["tags"]["error"] == line


def test_outside_libraries_errors_in_a_sweep_become_one_line_naming_the_setting(tmp_path):
    from joblib import Parallel, delayed

    from pipeline.sweeps.guard import Launch, describe

    launch = Launch(OmegaConf.create({"hydra": {"overrides": {"hydra": ["hydra.launcher.n_jobs=0", "hydra.verbose=1"]}}}),
                    Path("/proc/forbidden"))
    with pytest.raises(ValueError) as joblib_error:
        Parallel(n_jobs=0)(delayed(abs)(i) for i in range(2))
    assert describe(joblib_error.value, launch) == (
        "hydra.launcher.n_jobs=0: joblib refused it: ValueError: n_jobs == 0 in Parallel has no meaning")
    with pytest.raises(OSError) as unwritable:
        Path("/proc/forbidden").mkdir(parents=True)
    assert describe(unwritable.value, launch) == ("hydra.sweep.dir=/proc/forbidden: cannot create or write the "
                                                  "sweep's folder (/proc/forbidden: No such file or directory)")
    with pytest.raises(ZeroDivisionError) as ours:  # a bug of our own keeps its traceback
        print(1 / len([]))
    assert describe(ours.value, launch) is None


def _run_sweep(tmp_path: Path, db: Path, *args: str, **popen) -> subprocess.Popen:
    Tracker(f"sqlite:///{db}", "hgd-sweep").require()  # the store made here: MLflow's lines creating it are not the sweep's
    return subprocess.Popen(
        [sys.executable, "-m", "pipeline.sweep", "-m", f"hydra.sweep.dir={tmp_path / 'sweep'}", *args, "protocol=smoke",
         "eval=smoke", "protocol.seeds=[1]", f"tracking.uri=sqlite:///{db}"],  # args after the sweep dir: theirs wins
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}, **popen)


@pytest.mark.slow(seconds=30)
@pytest.mark.parametrize("args, job, message, others", [
    (["method=bc", "eval.tau_multiple=1,0,-1"], "job 1 (method=bc eval.tau_multiple=0 ", "eval.tau_multiple must lie in",
     " (refused too: job 2)"),
    # what Hydra's merge onto the schema would have coerced or ignored: checked per job as compose checks it
    (["method=dagger", "env.terminate_on_collision=true,1"], "job 1 (method=dagger env.terminate_on_collision=1 ",
     "config key 'env.terminate_on_collision' is true or false, got 1", ""),
    (["method=dagger", "schedule=exponential,linear", "methods.dagger.schedule.decay=0.7"],
     "job 1 (method=dagger schedule=linear ", "methods.dagger.schedule.decay: the linear schedule does not read it", ""),
], ids=["range", "bool", "schedule-key"])
def test_a_refused_value_in_a_sweep_names_its_job_before_any_starts_and_leaves_no_run_running(tmp_path, mlflow_db, args,
                                                                                               job, message, others):
    _, err = _run_sweep(tmp_path, mlflow_db, *args).communicate(timeout=300)
    (line,) = err.splitlines()
    assert line.startswith(f"error: {job}") and message in line
    assert line.endswith(f"{others}; no job was started")
    assert not (tmp_path / "sweep").exists(), "refused before any job started"
    (parent,) = store_runs(mlflow_db).values()
    assert parent["status"] == "FAILED" and parent["tags"]["error"] == line.removeprefix("error: ")


@pytest.mark.slow(seconds=30)
@pytest.mark.parametrize("setting, message", [
    ("hydra.launcher.n_jobs=0", "error: hydra.launcher.n_jobs=0: joblib refused it: ValueError: n_jobs == 0 in "
                                "Parallel has no meaning"),
    ("hydra.sweep.dir=/proc/forbidden", "error: hydra.sweep.dir=/proc/forbidden: cannot create or write the sweep's "
                                        "folder (/proc/forbidden: No such file or directory)")])
def test_a_launchers_error_ends_a_sweep_with_one_line_and_exit_2(tmp_path, mlflow_db, setting, message):
    sweep = _run_sweep(tmp_path, mlflow_db, "method=bc", setting)
    _, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 2 and err.splitlines() == [message]
    assert [r["status"] for r in store_runs(mlflow_db).values()] == ["FAILED"]


@pytest.mark.slow(seconds=60)
def test_a_killed_sweep_job_is_one_line_naming_it_and_leaves_no_run_running(tmp_path, mlflow_db):
    sweep = _run_sweep(tmp_path, mlflow_db, "method=bc,dagger")
    started = tmp_path / "sweep" / "1" / "job_started.json"
    deadline = time.monotonic() + 240
    while not started.exists() and sweep.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    if not started.exists():
        pytest.fail(f"job 1 never started: {sweep.communicate(timeout=300)[1][-2000:]}")
    os.kill(json.loads(started.read_text())["pid"], signal.SIGKILL)  # job 1's joblib worker
    _, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 2
    (line,) = err.splitlines()
    assert line.startswith("error: job 1 (method=dagger ") and " was killed (SIGKILL: its worker process died)" in line
    runs = list(store_runs(mlflow_db).values())
    (parent,) = [r for r in runs if r["name"].startswith("sweep ")]
    (job,) = [r for r in runs if r["name"].startswith("job 1: ")]
    assert parent["status"] == "FAILED" and job["status"] == "KILLED" and "RUNNING" not in [r["status"] for r in runs]
