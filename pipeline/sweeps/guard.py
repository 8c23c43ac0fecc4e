"""A sweep's failures, seen from the launching process: each ends as one line with exit status 2,
and no MLflow run of the sweep is left RUNNING.

- Before any job starts, every job's config is composed (as Hydra's basic sweeper will) and
  checked by pipeline.base.config.validate: a refused value names its job and overrides.
- Each job records its start in its folder (job_started.json: number, overrides, worker process,
  MLflow run), so that when the sweep stops the launcher knows which runs to end and whom to name.
- A job killed under the joblib launcher (its worker ended by a signal: SIGKILL, the OOM killer)
  is named from loky's own record of the dead worker; the jobs stopped with it end KILLED too.
- Errors of the libraries underneath (Hydra's composition, joblib's settings, an unwritable
  hydra.sweep.dir) become one line naming the setting; HYDRA_FULL_ERROR=1 keeps the traceback.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing
import multiprocessing.util
import os
import re
import signal
from pathlib import Path

from omegaconf import DictConfig, open_dict

from hgd.errors import ConfigError, HgdError
from pipeline.base.atomic import write_json
from pipeline.base.config import check_overrides, hydra_message, unparsable, validate
from pipeline.base.errors import fail
from pipeline.tracking.tracker import Tracker

STARTED = "job_started.json"
BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
LAUNCHER_LIBRARIES = ("joblib", "hydra_plugins", "submitit", "ray")
# for the processes the sweep starts: a killed worker's semaphore (tqdm's lock), which Python's resource
# tracker cleans up with a warning at its exit; the sweep's own line says why the worker died
QUIET_LEAKS = "ignore:resource_tracker:UserWarning"


def job_label(num: int, overrides: list[str]) -> str:
    return f"job {num} ({' '.join(overrides) or 'the defaults'})"


def record_start(job_dir: Path, num: int, overrides: list[str], run_id: str | None) -> None:
    """The job's start, for the launcher: which worker process runs it and its MLflow run."""
    write_json(job_dir / STARTED, {"job": num, "overrides": overrides, "run_id": run_id, "pid": os.getpid(),
                                   "worker": multiprocessing.current_process().name})


def planned_jobs(config: DictConfig) -> list[list[str]] | None:
    """Each job's overrides, in job-number order, as Hydra's basic sweeper splits them (None: another sweeper)."""
    if config.hydra.sweeper.get("_target_") != BASIC_SWEEPER:
        return None
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:  # Hydra's own split (a private module): a Hydra that moved it skips the check, not the sweep
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

        params = [f"{k}={v}" for k, v in (config.hydra.sweeper.get("params") or {}).items()]
        parser = OverridesParser.create(config_loader=GlobalHydra.instance().config_loader())
        batches = BasicSweeper.split_arguments(parser.parse_overrides([*params, *config.hydra.overrides.task]), None)
    except (ImportError, AttributeError, TypeError):
        return None
    return [job for batch in batches for job in batch]


def check_jobs(config: DictConfig) -> int:
    """Compose and validate every job's config before any starts; a refused one is a ConfigError naming
    the first refused job and its overrides (and the numbers of the others). Returns the number of jobs."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    jobs = planned_jobs(config)
    if jobs is None:
        return 0
    loader = GlobalHydra.instance().config_loader()
    refused: dict[int, str] = {}
    for num, overrides in enumerate(jobs):
        try:
            job_cfg = loader.load_sweep_config(config, list(overrides))
            with open_dict(job_cfg):
                del job_cfg["hydra"]
            check_overrides(job_cfg, list(overrides))
            validate(job_cfg)
        except HgdError as exc:
            refused[num] = f"{job_label(num, overrides)}: {exc}"
        except (HydraException, OmegaConfBaseException) as exc:
            refused[num] = f"{job_label(num, overrides)}: {hydra_message(exc)}"
        except ValueError as exc:  # Hydra's parser, e.g. an integer of more digits than Python converts
            refused[num] = f"{job_label(num, overrides)}: {unparsable(list(overrides), exc)}"
    if refused:
        first, *others = refused
        more = f" (refused too: job {', '.join(map(str, others))})" if others else ""
        raise ConfigError(f"{refused[first]}{more}; no job was started")
    return len(jobs)


class WorkerDeaths(logging.Filter):
    """loky's debug record of the workers whose death broke the pool ({'LokyProcess-2': -9}), caught
    on multiprocessing's logger (which has no handler: nothing is printed, and the workers it hands
    its level to print nothing either)."""

    PATTERN = re.compile(r"'([^']+)': (-?\d+)")

    def __init__(self) -> None:
        super().__init__()
        self.dead: dict[str, int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if "might have caused the breakage" in message:
            self.dead.update({name: int(code) for name, code in self.PATTERN.findall(message)})
        return False

    def install(self) -> None:
        """On multiprocessing's logger, replacing the filter of an earlier sweep in this process."""
        logger = multiprocessing.util.get_logger()
        if not logger.handlers:  # loky copies a handler's format to its workers; with none it copies the level only
            logger.setLevel(logging.DEBUG)
            for earlier in [f for f in logger.filters if isinstance(f, WorkerDeaths)]:
                logger.removeFilter(earlier)
            logger.addFilter(self)


@dataclasses.dataclass
class Launch:
    """What the launching process knows of the sweep it runs."""

    config: DictConfig
    sweep_dir: Path
    tracker: Tracker | None = None
    parent: str | None = None
    deaths: WorkerDeaths = dataclasses.field(default_factory=WorkerDeaths)

    def started(self) -> list[dict]:
        out = []
        for path in sorted(self.sweep_dir.glob(f"*/{STARTED}")):
            try:
                record = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(record, dict):
                out.append({**record, "dir": path.parent, "mtime": path.stat().st_mtime})
        return out

    def close(self, status: str, error: str) -> None:
        """The parent run ends `status`; every job run still RUNNING ends KILLED (it stopped with the sweep)."""
        if self.tracker is None:
            return
        for job in self.started():
            run = job.get("run_id")
            if run and self.tracker.status(run) == "RUNNING":
                self.tracker.set_tags(run, {"error": f"stopped with the sweep: {error}"})
                self.tracker.end_run(run, "KILLED")
        if self.parent:
            self.tracker.set_tags(self.parent, {"error": error})
            self.tracker.end_run(self.parent, status)


_launch: Launch | None = None


class Stop(BaseException):
    """An error of the sweep's callback, carried past Hydra's callback runner (which would turn an
    Exception into a warning and go on: the jobs would start, or the parent run stay RUNNING)."""

    def __init__(self, error: Exception) -> None:
        super().__init__(str(error))
        self.error = error


def stopping(method):
    """A callback method whose errors stop the sweep (as Stop)."""
    def wrapped(*args, **kwargs):
        try:
            return method(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - handed to guarded() whole
            raise Stop(exc) from exc
    return wrapped


def begin(launch: Launch) -> None:
    global _launch
    _launch = launch
    launch.deaths.install()


def _killed(exc: BaseException, launch: Launch | None) -> str:
    """Which job a dead worker was running, from loky's record and the jobs' start records."""
    dead = launch.deaths.dead if launch else {}
    codes = set(dead.values()) or {int(c) for c in re.findall(r"\((-?\d+)\)", str(exc))}
    how = ", ".join(signal.Signals(-c).name if c < 0 and -c in signal.valid_signals() else f"exit code {c}"
                    for c in sorted(codes)) or "unknown cause"
    started = launch.started() if launch else []
    unfinished = [j for j in started if not (j["dir"] / "job_result.json").exists()]
    by_worker = [max((j for j in started if j.get("worker") == name), key=lambda j: j["mtime"], default=None)
                 for name in dead]
    culprits = [j for j in by_worker if j is not None] or unfinished
    names = " or ".join(job_label(int(j["job"]), list(j.get("overrides") or [])) for j in culprits) or "a job"
    others = [j for j in unfinished if j not in culprits]
    tail = f"; {len(others)} other running job(s) stopped with it" if others else ""
    return f"{names} was killed ({how}: its worker process died){tail}; the sweep stopped"


def describe(exc: BaseException, launch: Launch | None) -> str | None:
    """One line for a failure of the sweep that is not a bug of hgd's own (None: keep the traceback)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(exc, HgdError):
        return str(exc)
    if isinstance(exc, (HydraException, OmegaConfBaseException)):
        return hydra_message(exc)
    if type(exc).__name__ in ("TerminatedWorkerError", "BrokenProcessPool"):
        return _killed(exc, launch)
    if isinstance(exc, OSError) and exc.filename is not None:
        what = f"{exc.filename}: {exc.strerror or type(exc).__name__}"
        if launch is not None and str(exc.filename).startswith(str(launch.sweep_dir)):
            return f"hydra.sweep.dir={launch.sweep_dir}: cannot create or write the sweep's folder ({what})"
        return what
    module = _module(exc.__traceback__)
    if module in LAUNCHER_LIBRARIES:
        settings = [o for o in (launch.config.hydra.overrides.hydra if launch else []) if o.startswith("hydra.launcher")]
        where = " ".join(settings) or "the launcher's settings"
        return f"{where}: {module} refused it: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    return None


def _module(tb) -> str:
    """The top-level package of the innermost frame of a traceback ("" without one)."""
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return "" if tb is None else str(tb.tb_frame.f_globals.get("__name__", "")).split(".")[0]


def guarded(main) -> None:
    """Run the Hydra entry point `main`; whatever stops the sweep ends its MLflow runs, and one line says why."""
    keep_traceback = os.environ.get("HYDRA_FULL_ERROR") == "1"
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises here instead of printing a stripped traceback
    os.environ["PYTHONWARNINGS"] = ",".join(filter(None, (os.environ.get("PYTHONWARNINGS"), QUIET_LEAKS)))
    try:
        main()
    except SystemExit as exc:  # a job's own refusal (it printed its line) or a finished --help
        if exc.code not in (0, None) and _launch is not None:
            _launch.close("FAILED", f"a job failed (exit status {exc.code}): its run's error tag says why")
        raise
    except KeyboardInterrupt:
        if _launch is not None:
            _launch.close("KILLED", "interrupted")
        fail("interrupted; the sweep's MLflow runs end KILLED", 130)
    except (Exception, Stop) as caught:  # noqa: BLE001 - every failure ends the runs; only ours keep their traceback
        exc = caught.error if isinstance(caught, Stop) else caught
        line = None if keep_traceback else describe(exc, _launch)
        if _launch is not None:
            _launch.close("FAILED", line or f"{type(exc).__name__}: {exc}")
        if line is None:
            raise exc from None
        fail(line)
