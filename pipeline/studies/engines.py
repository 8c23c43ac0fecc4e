"""Where the condition study's units run: an existing engine, chosen by `engine=local|ray|submitit`.

- local: joblib's process pool on this machine (the library behind the sweeps' default Hydra
  launcher), `engine.jobs` units at once; `engine.jobs=1` runs them one after another in process.
- ray: one Ray task per unit (`engine.cpus` CPUs each), on the cluster at `engine.address`
  (HEAD:6379, or `auto` for the one `ray start` runs on this machine); without an address a Ray of
  its own on this machine with engine.jobs x engine.cpus CPUs. A task whose worker dies is
  resubmitted up to `engine.retries` times (Ray's max_retries): the unit resumes (pipeline.studies.units).
- submitit: one job per unit through submitit's AutoExecutor (the library behind the sweeps'
  Hydra submitit launcher): `engine.cluster=slurm` submits a SLURM job array from a login node
  (`engine.partition`, `engine.timeout_min`, `engine.mem_gb`, `engine.cpus` per job), `local` runs
  the same path as local processes (every unit at once: submitit's local executor has no queue),
  `debug` in this process.

There is no scheduler here: `started(cfg)` checks and connects the engine (a bad setting or an
unreachable cluster is a ConfigError naming the key, before any work) and yields `map(fn, items)`,
which runs fn on every item through the engine and returns the results in the items' order. A
worker imports this checkout's code: the engine hands its workers PYTHONPATH = the repository root.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import socket
import types
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from hgd.errors import ConfigError
from pipeline.base.config import ROOT

ENGINES = ("local", "ray", "submitit")
CLUSTERS = ("slurm", "local", "debug")
OWN_RAY_STORE = 100 << 20  # a Ray of its own: the units hand back small dicts, not arrays

Map = Callable[[Callable[[Any], Any], list], list]


@dataclasses.dataclass(frozen=True)
class EngineConfig:
    kind: str = "local"  # local | ray | submitit
    jobs: int = 2  # units at once on this machine (local; a Ray of its own gets jobs x cpus CPUs)
    cpus: int = 1  # CPUs per unit: its training seeds run over that many processes (Ray's num_cpus, SLURM's cpus_per_task)
    address: str | None = None  # ray: a running cluster (HEAD:6379, ray://HEAD:10001 or auto); None: a Ray of its own
    retries: int = 3  # ray: resubmissions of a unit whose worker died (Ray's max_retries)
    cluster: str = "slurm"  # submitit: slurm | local | debug
    partition: str | None = None  # submitit on SLURM: the partition (None: the cluster's default)
    timeout_min: int = 60  # submitit: a job's time limit
    mem_gb: int = 8  # submitit: a job's memory

    def __post_init__(self) -> None:
        if self.kind not in ENGINES:
            raise ConfigError(f"engine: unknown engine {self.kind!r} (known: {', '.join(ENGINES)})")
        if self.cluster not in CLUSTERS:
            raise ConfigError(f"engine.cluster: unknown submitit cluster {self.cluster!r} (known: {', '.join(CLUSTERS)})")
        for key in ("jobs", "cpus", "timeout_min", "mem_gb"):
            if getattr(self, key) < 1:
                raise ConfigError(f"engine.{key} must be at least 1, got {getattr(self, key)}")
        if self.retries < 0:
            raise ConfigError(f"engine.retries must be at least 0, got {self.retries}")


def engine_config(args: dict[str, str]) -> EngineConfig:
    """EngineConfig from `engine=KIND` and `engine.<key>=value` arguments (the rest is ignored)."""
    fields = {f.name: f for f in dataclasses.fields(EngineConfig)}
    hints = typing.get_type_hints(EngineConfig)
    values: dict[str, Any] = {}
    for arg, text in args.items():
        if arg == "engine":
            values["kind"] = text
        elif arg.startswith("engine."):
            key = arg.removeprefix("engine.")
            if key not in fields or key == "kind":
                raise ConfigError(f"{arg}: unknown engine setting (known: engine={'|'.join(ENGINES)}, "
                                  + ", ".join(f"engine.{k}" for k in fields if k != "kind") + ")")
            values[key] = _parse(arg, text, hints[key])
    return EngineConfig(**values)


def _parse(key: str, text: str, hint: Any) -> Any:
    optional = isinstance(hint, types.UnionType) and type(None) in typing.get_args(hint)
    if optional and text.lower() in ("", "null", "none"):
        return None
    kind = next(t for t in typing.get_args(hint) if t is not type(None)) if optional else hint
    try:
        return kind(text)
    except ValueError:
        raise ConfigError(f"{key}: expected {kind.__name__}, got {text!r}") from None


def worker_env() -> dict[str, str]:
    """What a worker process needs in its environment to import this checkout's hgd and pipeline."""
    path = [str(ROOT), *[p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and p != str(ROOT)]]
    return {"PYTHONPATH": os.pathsep.join(path)}


@contextlib.contextmanager
def started(cfg: EngineConfig, scratch: Path) -> Iterator[Map]:
    """The engine, checked and connected (ConfigError naming the key otherwise); yields map(fn, items).
    `scratch` holds what the engine keeps of its jobs (submitit's logs and pickles)."""
    with {"local": _local, "ray": _ray, "submitit": _submitit}[cfg.kind](cfg, scratch) as run:
        yield run


@contextlib.contextmanager
def _local(cfg: EngineConfig, scratch: Path) -> Iterator[Map]:
    from joblib import Parallel, delayed

    def run(fn: Callable[[Any], Any], items: list) -> list:
        jobs = max(1, min(cfg.jobs, len(items)))
        return list(Parallel(n_jobs=jobs, backend="loky")(delayed(fn)(item) for item in items))

    yield run


def _reachable(key: str, address: str) -> None:
    """A TCP connection to host:port within 5 s, else a ConfigError naming `key` (Ray itself waits minutes)."""
    host, _, port = address.split("://")[-1].rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"{key}: expected HOST:PORT (or auto), got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise ConfigError(f"{key}: no Ray cluster reachable at {address} ({exc.strerror or exc}); "
                          "start one with `ray start --head` or leave engine.address unset for a Ray of its own") from None


LOCAL_RAY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray's local-only mode, every socket on 127.0.0.1


def local_ray_only() -> None:
    """A Ray of its own on this machine listens on the loopback address only: without this its
    head, raylet and workers open about ten sockets on every interface (measured: `ss -ltnp`
    during `ray.init()`, 11 of 12 on 0.0.0.0 or the host's address; none with it). Ray reads the
    variable when it is imported; a value the user set is kept."""
    os.environ.setdefault(LOCAL_RAY_ENV, "0")


@contextlib.contextmanager
def _ray(cfg: EngineConfig, scratch: Path) -> Iterator[Map]:
    if not cfg.address and not os.environ.get("RAY_ADDRESS"):  # RAY_ADDRESS: ray.init joins that cluster
        local_ray_only()
    try:
        import ray
    except ImportError:
        raise ConfigError("engine=ray needs ray: pip install -e '.[cluster]' (scripts/setup.sh installs it)") from None
    if cfg.address and cfg.address != "auto":
        _reachable("engine.address", cfg.address)
    kwargs: dict[str, Any] = {"runtime_env": {"env_vars": worker_env()}, "log_to_driver": True,
                              "configure_logging": False}
    if cfg.address:
        kwargs["address"] = cfg.address
    else:  # a Ray of its own on this machine
        kwargs.update(num_cpus=cfg.jobs * cfg.cpus, include_dashboard=False, object_store_memory=OWN_RAY_STORE)
    try:
        ray.init(**kwargs)
    except Exception as exc:  # noqa: BLE001 - whatever Ray refuses, named by the setting
        where = f"engine.address {cfg.address}" if cfg.address else "engine=ray (a Ray of its own on this machine)"
        raise ConfigError(f"{where}: Ray did not start or join ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    try:
        def run(fn: Callable[[Any], Any], items: list) -> list:
            task = ray.remote(num_cpus=cfg.cpus, max_retries=cfg.retries)(fn)
            return ray.get([task.remote(item) for item in items])

        yield run
    finally:
        ray.shutdown()


@contextlib.contextmanager
def _submitit(cfg: EngineConfig, scratch: Path) -> Iterator[Map]:
    try:
        import submitit
    except ImportError:
        raise ConfigError("engine=submitit needs submitit: pip install -e '.[cluster]' (scripts/setup.sh installs it)") from None
    if cfg.cluster == "slurm" and shutil.which("sbatch") is None:
        raise ConfigError("engine.cluster=slurm: no `sbatch` here (run the study on a SLURM login node); "
                          "engine.cluster=local runs the same path as local processes")
    executor = submitit.AutoExecutor(folder=scratch / "submitit" / "%j", cluster=cfg.cluster)
    params: dict[str, Any] = {"timeout_min": cfg.timeout_min, "cpus_per_task": cfg.cpus, "mem_gb": cfg.mem_gb,
                              "name": "hgd-study"}
    if cfg.cluster == "slurm":
        params["slurm_setup"] = [f"export PYTHONPATH={worker_env()['PYTHONPATH']}"]
        if cfg.partition:
            params["slurm_partition"] = cfg.partition
    executor.update_parameters(**params)
    previous = os.environ.get("PYTHONPATH")
    os.environ.update(worker_env())  # submitit's local processes inherit this process's environment
    try:
        def run(fn: Callable[[Any], Any], items: list) -> list:
            return [job.result() for job in executor.map_array(fn, items)]

        yield run
    finally:
        if previous is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = previous
