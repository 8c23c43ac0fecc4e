"""The condition study past one machine: its engines (pipeline.studies.engines), its MLflow runs
(pipeline.studies.tracking), bad settings refused before any work, and resuming after a worker is
killed mid-unit. The slow tests run the smoke spec (conf/study/smoke.yaml) under engine=local and on
a Ray of its own on this machine, and a one-unit study against a local `mlflow server`."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from hgd.algorithms.methods import ALL_METHODS
from pipeline import study
from pipeline.studies.engines import EngineConfig, started
from pipeline.studies.tracking import StudyRun, log_unit, open_study_run
from pipeline.tracking.tracker import Tracker

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "conf" / "study" / "smoke.yaml"
# one machine: Ray on the loopback address only (tests/test_launchers.py says why)
ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _needs(module: str) -> None:
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} is not installed (pip install -e '.[cluster]')")


def tiny_spec(tmp_path: Path, **changes) -> Path:
    doc = {"seeds": [1], "methods": ["bc"], "base": ["protocol=smoke", "eval=smoke"],
           "extra": [{"name": "only"}], **changes}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


# -- bad settings: refused by name, exit 2, before any work --------------------------------------
@pytest.mark.parametrize(("args", "message"), [
    (["engine=slurm"], "engine: unknown engine 'slurm' (known: local, ray, submitit)"),
    (["engine.cpus=0"], "engine.cpus must be at least 1"),
    (["engine.adress=h:1"], "engine.adress: unknown engine setting"),
    (["engine.jobs=two"], "engine.jobs: expected int"),
    (["engine=submitit", "engine.cluster=pbs"], "engine.cluster: unknown submitit cluster 'pbs'"),
    (["tracking.urii=x"], "tracking.urii"),
])
def test_a_bad_engine_setting_is_refused_naming_the_key(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exit_:
        study.main([f"spec={tiny_spec(tmp_path)}", f"out={tmp_path / 'out'}", "tracking.enabled=false", *args])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_unreachable_ray_address_is_refused_before_any_work(tmp_path, capsys):
    _needs("ray")
    address = f"127.0.0.1:{_free_port()}"
    start = time.perf_counter()
    with pytest.raises(SystemExit) as exit_:
        study.main([f"spec={tiny_spec(tmp_path)}", f"out={tmp_path / 'out'}", "tracking.enabled=false",
                    "engine=ray", f"engine.address={address}"])
    assert exit_.value.code == 2 and f"engine.address: no Ray cluster reachable at {address}" in capsys.readouterr().err
    assert time.perf_counter() - start < 20 and not (tmp_path / "out").exists()


def test_an_unreachable_mlflow_server_is_refused_before_any_work(tmp_path, capsys):
    uri = f"http://127.0.0.1:{_free_port()}"
    start = time.perf_counter()
    with pytest.raises(SystemExit) as exit_:
        study.main([f"spec={tiny_spec(tmp_path)}", f"out={tmp_path / 'out'}", "tracking=server", f"tracking.uri={uri}"])
    assert exit_.value.code == 2 and f"tracking.uri {uri}: the MLflow store cannot be reached" in capsys.readouterr().err
    assert time.perf_counter() - start < 30 and not (tmp_path / "out").exists()


@pytest.mark.parametrize("cfg", [EngineConfig(jobs=2), EngineConfig(jobs=1), EngineConfig("submitit", cluster="debug")],
                         ids=["local", "local-in-process", "submitit-debug"])
def test_an_engine_returns_every_result_in_the_items_order(tmp_path, cfg):
    _needs("submitit")
    with started(cfg, tmp_path) as run_all:
        assert run_all(abs, [-3, 2, -1, 0]) == [3, 2, 1, 0]


LISTENERS = """
import ipaddress, os, sys
import psutil
from pipeline.studies.engines import EngineConfig, started
def negate(x):
    return -x
with started(EngineConfig("ray", jobs=1), __import__("pathlib").Path(sys.argv[1])) as run_all:
    assert run_all(negate, [2]) == [-2]
    ours = {p.pid for p in psutil.Process().children(recursive=True)}
    bound = [c.laddr.ip for c in psutil.net_connections("tcp") if c.status == "LISTEN" and c.pid in ours]
    print(len(bound), *(ip for ip in bound if not ipaddress.ip_address(ip.removeprefix("::ffff:")).is_loopback))
"""


@pytest.mark.slow(seconds=60)
def test_a_ray_of_its_own_listens_on_the_loopback_address_only(tmp_path):
    _needs("ray")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    out = subprocess.run([sys.executable, "-c", LISTENERS, str(tmp_path)], capture_output=True, text=True, env=env,
                         timeout=120, cwd=Path(__file__).resolve().parent.parent)
    assert out.returncode == 0, out.stderr[-2000:]
    count, *elsewhere = out.stdout.split()
    assert int(count) >= 3 and elsewhere == []  # Ray's head, raylet and a worker listen, on 127.0.0.1 alone


# -- MLflow: one parent run per study, every unit once -----------------------------------------
def _results(seeds: list[int]) -> dict:
    one = {"mean": 0.1, "ci": None, "per_seed": [0.1] * len(seeds), "n": len(seeds)}
    data = {"final": {"collision_rate": one}, "training": {"labels": one}, "learning_curves": [[]] * len(seeds)}
    return {"seeds": seeds, "methods": {"bc": data, "hgdagger": data}, "git_commit": "abc", "config_sha256": "f00"}


def _children(tracker: Tracker, parent: str) -> list[str]:
    return sorted(r.data.tags["unit"] for r in tracker.search(f"tags.mlflow.parentRunId = '{parent}'"))


def test_the_study_run_is_resumed_and_every_unit_is_logged_once(tmp_path):
    tracker = Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}", "hgd-study")
    tracker.require()
    run = open_study_run(tracker, tmp_path, "s", "key-1", {})
    assert open_study_run(tracker, tmp_path, "s", "key-1", {}) == run  # a rerun of the same study: the same run
    cond, cfg = {"name": "c", "overrides": ["a=1"], "levels": {"f": "hi"}}, OmegaConf.create({"protocol": {"epochs": 0}})
    from pipeline.base.layout import Layout

    log_unit(run, cond, cfg, Layout(tmp_path / "c"), _results([1, 2]))
    units = ["c/bc/seed_1", "c/bc/seed_2", "c/hgdagger/seed_1", "c/hgdagger/seed_2"]
    assert _children(tracker, run.run_id) == units
    # a worker killed while logging left a run unfinished: the rerun replaces it, and logs nothing twice
    tracker.start_run("c hgdagger seed 2", tags={"condition": "c", "unit": "c/hgdagger/seed_2"}, parent_run_id=run.run_id)
    log_unit(run, cond, cfg, Layout(tmp_path / "c"), _results([1, 2]))
    found = tracker.search(f"tags.mlflow.parentRunId = '{run.run_id}'")
    assert sorted(r.data.tags["unit"] for r in found) == units and {r.info.status for r in found} == {"FINISHED"}
    tags = next(r.data.tags for r in found if r.data.tags["unit"] == "c/bc/seed_1")
    assert {k: tags[k] for k in ("study", "condition", "overrides", "git_commit", "config_sha256", "method", "seed",
                                 "factor.f")} == {"study": "s", "condition": "c", "overrides": "a=1", "git_commit": "abc",
                                                  "config_sha256": "f00", "method": "bc", "seed": "1", "factor.f": "hi"}
    other = open_study_run(tracker, tmp_path, "s", "key-2", {})  # another spec or config: a run of its own
    assert other.run_id != run.run_id and _children(tracker, other.run_id) == []


# -- end to end ----------------------------------------------------------------------------------
def run_study(out: Path, *args: str, spec: Path = SMOKE, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, "-m", "pipeline.study", f"spec={spec}", f"out={out / 'study'}",
                           f"tracking.uri=sqlite:///{out / 'mlflow.db'}", *args],
                          cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=900)
    if check:
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


def study_runs(uri: str) -> tuple[list, list]:
    """(the study runs, the runs under them) of experiment hgd-study at uri."""
    tracker = Tracker(uri, "hgd-study")
    parents = tracker.search("tags.pipeline = 'study'")
    children = [r for p in parents for r in tracker.search(f"tags.mlflow.parentRunId = '{p.info.run_id}'")]
    return parents, children


def assert_tracked_once(uri: str, conditions: list[str], methods: int, seeds: int) -> None:
    parents, children = study_runs(uri)
    assert len(parents) == 1 and parents[0].data.tags["study"] and parents[0].info.status == "FINISHED"
    units = [r.data.tags["unit"] for r in children]
    assert len(units) == len(set(units)) == len(conditions) * methods * seeds
    assert {u.split("/")[0] for u in units} == set(conditions) and {r.info.status for r in children} == {"FINISHED"}


def per_seed(doc: dict) -> dict:
    """Every condition's per-seed final figures, by condition, method and metric."""
    return {c["name"]: {m: {k: v["per_seed"] for k, v in d["final"].items() if isinstance(v, dict) and "per_seed" in v}
                        for m, d in c["methods"].items()} for c in doc["conditions"]}


@pytest.fixture(scope="module")
def local_smoke(tmp_path_factory) -> Path:
    """The smoke spec under engine=local: the reference the others are compared with."""
    out = tmp_path_factory.mktemp("local")
    run_study(out, "engine=local")
    return out


@pytest.mark.slow(seconds=240)
def test_local_and_ray_engines_agree_on_the_smoke_spec(tmp_path, local_smoke):
    _needs("ray")
    run_study(tmp_path, "engine=ray")  # a Ray of its own on this machine
    local, ray = (json.loads((d / "study" / "study.json").read_text()) for d in (local_smoke, tmp_path))
    assert [c["name"] for c in ray["conditions"]] == [c["name"] for c in local["conditions"]] == ["nominal", "random"]
    assert per_seed(ray) == per_seed(local) and len(ray["conditions"][0]["methods"]) == len(ALL_METHODS)
    assert (tmp_path / "study" / "study.json").read_bytes() == (local_smoke / "study" / "study.json").read_bytes()
    for out in (local_smoke, tmp_path):
        assert_tracked_once(f"sqlite:///{out / 'mlflow.db'}", ["nominal", "random"], methods=5, seeds=2)


@pytest.mark.slow(seconds=150)
def test_a_worker_killed_mid_unit_leaves_a_study_that_a_rerun_finishes_with_the_same_results(tmp_path, local_smoke):
    _needs("ray")
    args = ["engine=ray", "engine.retries=0", "only=nominal"]  # no retry by Ray: the rerun is the study's own
    cmd = [sys.executable, "-m", "pipeline.study", f"spec={SMOKE}", f"out={tmp_path / 'study'}",
           f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}", *args]
    first = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    unit = tmp_path / "study" / "nominal"
    end = time.monotonic() + 300
    while not (unit / "metrics" / "train-0.json").exists():  # mid-unit: its first stage finished
        if first.poll() is not None or time.monotonic() > end:
            first.kill()
            pytest.fail(f"the study ended or stalled before its first stage: {first.communicate()[0][-3000:]}")
        time.sleep(0.2)
    os.kill(json.loads((unit / "worker.json").read_text())["pid"], signal.SIGKILL)
    output = first.communicate(timeout=120)[0]
    assert first.returncode == 1 and "rerun the same command to resume" in output, output[-3000:]
    assert not (unit / "done.json").exists()
    run_study(tmp_path, *args)
    again, reference = (json.loads((d / "study" / "study.json").read_text()) for d in (tmp_path, local_smoke))
    assert per_seed(again)["nominal"] == per_seed(reference)["nominal"]
    reference_unit = local_smoke / "study" / "nominal"
    for stage in sorted(p.name for p in (reference_unit / "metrics").glob("*.json")):
        assert (unit / "metrics" / stage).read_bytes() == (reference_unit / "metrics" / stage).read_bytes(), stage
    assert_tracked_once(f"sqlite:///{tmp_path / 'mlflow.db'}", ["nominal"], methods=5, seeds=2)


@pytest.mark.slow(seconds=90)
def test_a_study_logs_to_an_mlflow_server_and_a_rerun_adds_nothing(tmp_path):
    port = _free_port()
    server = subprocess.Popen([str(Path(sys.executable).parent / "mlflow"), "server", "--host", "127.0.0.1",
                               "--port", str(port), "--workers", "1",
                               "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
                               "--artifacts-destination", str(tmp_path / "artifacts")],
                              cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    uri = f"http://127.0.0.1:{port}"
    try:
        end = time.monotonic() + 180
        while True:  # its port opens before its app answers: wait for /health, then for the store itself
            try:
                with urllib.request.urlopen(f"{uri}/health", timeout=5) as answer:
                    if answer.status == 200:
                        break
            except OSError:
                pass
            assert server.poll() is None and time.monotonic() < end, "mlflow server did not start"
            time.sleep(0.5)
        with urllib.request.urlopen(f"{uri}/api/2.0/mlflow/experiments/search?max_results=1", timeout=60):
            pass
        spec = tiny_spec(tmp_path, seeds=[1, 2])
        for _ in range(2):  # the rerun finds the unit finished and its runs logged: it adds nothing
            run_study(tmp_path, "engine=local", "tracking=server", f"tracking.uri={uri}", spec=spec)
            assert_tracked_once(uri, ["only"], methods=1, seeds=2)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
