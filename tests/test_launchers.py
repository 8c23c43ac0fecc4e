"""Past one machine: every launcher config composes (`ray_cluster` is named apart from the plugin's
`ray`, which it extends: the same name made Hydra recurse), and the same smoke sweep through
Hydra's submitit_local launcher and on a local Ray cluster gives byte-identical job metrics to the
default joblib launcher, for the same seeds, with every job's MLflow run nested under the sweep's run.

Needs the `cluster` extra (hydra-submitit-launcher, hydra-ray-launcher; scripts/setup.sh installs
it); a launcher whose plugin is not installed is skipped, named."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import secrets
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
# two jobs (BC; HG-DAgger with its threshold and risk stages), two training seeds each
SWEEP = ["method=bc,hgdagger", "protocol=smoke", "eval=smoke", "protocol.seeds=[1,2]"]
# one machine: Ray on the loopback address only (on Linux it otherwise advertises the host's
# interface address even with --node-ip-address=127.0.0.1); a real cluster leaves this unset
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
ENV = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}", "PYTHONUNBUFFERED": "1", "HGD_JOBS": "1",
       **LOOPBACK}


def _needs(module: str, extra: str = "cluster") -> None:
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} is not installed (pip install -e '.[{extra}]')")


def sweep(folder: Path, *launcher: str, env: dict[str, str] = ENV) -> Path:
    """The smoke sweep through `launcher` overrides into folder/sweep, tracked in folder/mlflow.db."""
    run = subprocess.run([sys.executable, "-m", "pipeline.sweep", "-m", *launcher, *SWEEP,
                          f"tracking.uri=sqlite:///{folder / 'mlflow.db'}", f"hydra.sweep.dir={folder / 'sweep'}"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "Sweep summary" in run.stdout
    return folder / "sweep"


def job_metrics(sweep_dir: Path) -> dict[str, bytes]:
    """Every job's stage metric files, by job folder and name."""
    files = {f"{p.parent.parent.name}/{p.name}": p.read_bytes() for p in sweep_dir.glob("*/metrics/*.json")}
    assert files, f"no job metrics under {sweep_dir}"
    return files


def assert_nested(db: Path) -> None:
    """One sweep run, a run per job under it, a run per job and seed under those; all FINISHED."""
    with sqlite3.connect(db) as con:
        names = dict(con.execute("select run_uuid, name from runs"))
        status = set(dict(con.execute("select run_uuid, status from runs")).values())
        parents = dict(con.execute("select run_uuid, value from tags where key = 'mlflow.parentRunId'"))
    top = [r for r in names if r not in parents]
    jobs = [r for r in names if parents.get(r) in top]
    seeds = [r for r in names if parents.get(r) in jobs]
    assert [names[r].split()[0] for r in top] == ["sweep"], names
    assert len(jobs) == 2 and len(seeds) == 4 and len(names) == 7, names  # 2 jobs x 2 seeds
    assert status == {"FINISHED"}


@pytest.mark.parametrize("launcher", ["ray", "ray_cluster", "submitit_local", "slurm"])
def test_each_launcher_composes(launcher, monkeypatch):
    _needs("hydra_plugins.hydra_ray_launcher" if launcher.startswith("ray") else "hydra_plugins.hydra_submitit_launcher")
    from hydra import compose, initialize_config_dir

    monkeypatch.setenv("HGD_MLFLOW_PARENT_RUN", "abc123")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    target = cfg.hydra.launcher._target_.rsplit(".", 1)[1]
    assert target == {"ray": "RayLauncher", "ray_cluster": "RayLauncher", "submitit_local": "LocalLauncher",
                      "slurm": "SlurmLauncher"}[launcher]
    if launcher == "ray_cluster":  # joins a running cluster (no object store size) and nests the jobs' runs
        assert cfg.hydra.launcher.ray.init.object_store_memory is None
        assert cfg.hydra.launcher.ray.init.runtime_env.env_vars.HGD_MLFLOW_PARENT_RUN == "abc123"
        assert cfg.hydra.launcher.ray.remote.num_cpus == 2


@pytest.fixture(scope="session")
def joblib_sweep(tmp_path_factory, worker_id) -> Path:
    """The reference: the default launcher's sweep, run once per test session (shared by xdist workers)."""
    if worker_id == "master":
        return sweep(tmp_path_factory.mktemp("joblib"))
    from filelock import FileLock

    shared = tmp_path_factory.getbasetemp().parent  # this session's folder, above each worker's
    folder = shared / "joblib_sweep"
    with FileLock(str(shared / "joblib_sweep.lock")):
        if not (folder / "sweep" / "summary.json").exists():
            folder.mkdir(exist_ok=True)
            sweep(folder)
    return folder / "sweep"


@pytest.mark.slow
def test_the_joblib_reference_sweep_is_what_the_others_are_compared_with(joblib_sweep):
    metrics = job_metrics(joblib_sweep)
    # job 0 is BC (no threshold), job 1 HG-DAgger (threshold and risk): both ran every seed
    assert "1/threshold.json" in metrics and "0/threshold.json" not in metrics
    for job, method in (("0", "bc"), ("1", "hgdagger")):
        evaluate = json.loads(metrics[f"{job}/evaluate-{method}.json"])
        assert {"seed_1", "seed_2"} <= set(evaluate)
    assert_nested(joblib_sweep.parent / "mlflow.db")


@pytest.mark.slow
def test_submitit_local_gives_the_joblib_metrics(tmp_path, joblib_sweep):
    _needs("hydra_plugins.hydra_submitit_launcher")
    out = sweep(tmp_path, "hydra/launcher=submitit_local")
    assert job_metrics(out) == job_metrics(joblib_sweep)
    assert (out / "summary.json").read_bytes() == (joblib_sweep / "summary.json").read_bytes()
    assert_nested(tmp_path / "mlflow.db")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_cluster():
    """A one-node Ray cluster on 127.0.0.1 (2 CPUs), started with `ray start --head --block` in a
    process group of its own and ended through that process (not `ray stop`, which ends every Ray
    process on the machine). Yields (address, environment for its clients).

    Token authentication with a fresh token for the cluster and its clients: Ray >= 2.5x turns it
    on in `ray start` whenever ~/.ray/auth_token exists (any local `ray.init()` writes one) but
    not in a client whose RAY_AUTH_MODE is unset, which then cannot connect."""
    _needs("hydra_plugins.hydra_ray_launcher")
    env = {**ENV, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    port = _free_port()
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths must fit 107 bytes
    head = subprocess.Popen([str(BIN / "ray"), "start", "--head", "--block", "--node-ip-address=127.0.0.1",
                             f"--port={port}", "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
                             "--object-store-memory=80000000", f"--temp-dir={temp}"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        end = time.monotonic() + 120
        while (status := subprocess.run([str(BIN / "ray"), "status", f"--address={address}"], env=env,
                                        capture_output=True, text=True)).returncode != 0:
            if head.poll() is not None or time.monotonic() > end:
                # the machine cannot host a Ray node (shared memory, sockets): an environment's limit,
                # not the launcher's; once a cluster runs, its metrics must equal joblib's
                pytest.skip(f"could not start a local Ray cluster here: {status.stderr[-500:]}")
            time.sleep(1)
        yield address, env
    finally:
        head.terminate()  # the head drains and ends its raylet, GCS and workers (a signal to all at once stalls the drain)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)  # whatever of its group is left
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_a_ray_cluster_gives_the_joblib_metrics(tmp_path, ray_cluster, joblib_sweep):
    address, env = ray_cluster
    # remote.num_cpus=1: both jobs at once on the 2-CPU cluster
    out = sweep(tmp_path, "hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={address}",
                "hydra.launcher.ray.remote.num_cpus=1", env=env)
    assert job_metrics(out) == job_metrics(joblib_sweep)
    assert (out / "summary.json").read_bytes() == (joblib_sweep / "summary.json").read_bytes()
    assert_nested(tmp_path / "mlflow.db")  # the jobs ran on Ray's workers, yet under the sweep's run
