"""One unit of the condition study: a condition, every stage of its methods over every training seed,
in whichever process the engine runs it (pipeline.studies.engines), then its MLflow runs (pipeline.studies.tracking).

Resumable, in any worker that sees the same outputs folder: a finished condition leaves
<out>/<condition>/done.json (its overrides, methods, the hash of its config, its methods and the hgd
sources, the commit and its wall time) and is not recomputed; one finished at another fingerprint is
stale (state()): named, recomputed by a run, refused by a summary; an interrupted one (the same hash in fingerprint.json) resumes
after its last finished stage. A stage writes its artifacts atomically and its metrics file last,
so a worker killed mid-stage (kill -9) leaves that stage unfinished and nothing half-written, and
the rerun of the unit (Ray's retry, or the next run of the study) redoes only that stage onwards.
worker.json says which process on which host last took the unit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import socket
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hgd.errors import ConfigError, DataError, HgdError
from pipeline.base.atomic import write_json
from pipeline.runner import run_stages
from pipeline.sweeps.job import job_stages
from pipeline.base.layout import Layout
from pipeline.studies.tracking import StudyRun, log_unit
from pipeline.tracking.provenance import git_commit, science_sha256


@dataclasses.dataclass(frozen=True)
class Unit:
    """What a worker needs for one condition: plain data, picklable for every engine."""

    cond: dict  # {name, overrides, methods, levels} (pipeline.study.conditions)
    cfg: DictConfig  # its composed, validated config
    root: Path  # the study's outputs folder (absolute; shared by every worker)
    cpus: int = 1  # processes over which its training seeds run
    run: StudyRun | None = None  # the study's MLflow parent run, where the unit's runs go


def fingerprint(cfg: DictConfig, cond: dict) -> str:
    """What a finished condition is finished under: its resolved config, its methods and the hgd library's
    sources (science_sha256; the pipeline/ glue that writes its files is not part of it)."""
    text = OmegaConf.to_yaml(cfg, resolve=True) + json.dumps(cond["methods"]) + science_sha256()
    return hashlib.sha256(text.encode()).hexdigest()


def _marker(path: Path) -> str | None:
    try:
        return json.loads(path.read_text()).get("fingerprint")
    except (OSError, ValueError, AttributeError):
        return None


def run_unit(unit: Unit) -> dict:
    """The unit's results.json (computing what is not finished), after its runs are in MLflow."""
    results = finished(unit)
    return record(unit, compute(unit) if results is None else results)


def finished(unit: Unit) -> dict | None:
    """The condition's results.json where it finished under today's config, methods and hgd sources, else None
    (the launcher asks first: a finished unit is not sent to a worker at all)."""
    if state(unit.cond, unit.cfg, unit.root) == "done":
        return json.loads(_results_path(unit.root / unit.cond["name"]).read_text())
    return None


def _results_path(folder: Path) -> Path:
    """A finished condition's results.json: its report/ folder's, or the committed copy beside done.json."""
    return next((p for p in (folder / "report" / "results.json", folder / "results.json") if p.exists()),
                folder / "report" / "results.json")


def record(unit: Unit, results: dict) -> dict:
    """The unit's runs in MLflow (those not yet there); returns results."""
    if unit.run is not None:
        log_unit(unit.run, unit.cond, unit.cfg, Layout(unit.root / unit.cond["name"]), results)
    return results


def compute(unit: Unit) -> dict:
    """Every stage of the condition's methods into root/<name>; its results.json (report stage)."""
    cond, cfg = unit.cond, unit.cfg
    folder = unit.root / cond["name"]
    done, started = folder / "done.json", folder / "fingerprint.json"
    mark = fingerprint(cfg, cond)
    write_json(folder / "worker.json", {"host": socket.gethostname(), "pid": os.getpid()})
    t0 = time.perf_counter()
    layout, stages = Layout(folder), job_stages(cfg, tuple(cond["methods"]))
    if _marker(started) == mark:
        # an interrupted condition of the same config: a stage whose metrics file exists finished
        # (a stage writes it last, atomically, after its artifacts); the report always reruns
        stages = [s for s in stages if s[0] == "report" or not layout.metrics(s[0]).exists()]
    else:
        write_json(started, {"name": cond["name"], "fingerprint": mark})
    try:
        run_stages(stages, cfg, layout, show_progress=False, jobs=unit.cpus)
    except HgdError as exc:  # e.g. a P that leaves the expert's own driving outside: name the condition
        raise ConfigError(f"study condition {cond['name']!r}: {exc}") from None
    if science_sha256.__wrapped__() != science_sha256():  # the stages' processes may have read either version
        raise DataError(f"study condition {cond['name']!r}: the hgd sources changed while it ran; it is not "
                        "finished (rerun the study to compute it at the new sources)")
    write_json(done, {"name": cond["name"], "overrides": cond["overrides"], "methods": list(cond["methods"]),
                      "fingerprint": mark, "git_commit": git_commit(), "wall_s": round(time.perf_counter() - t0, 1)})
    print(f"study: condition {cond['name']} done", flush=True)
    return json.loads((folder / "report" / "results.json").read_text())


def state(cond: dict, cfg: DictConfig, root: Path) -> str:
    """"done" (finished at today's fingerprint: its config, methods and hgd sources), "stale" (finished at
    another: never mixed with today's), or "to do"."""
    folder = root / cond["name"]
    mark = _marker(folder / "done.json")
    if mark is None or not _results_path(folder).exists():
        return "to do"
    return "done" if mark == fingerprint(cfg, cond) else "stale"


def done_record(cond: dict, root: Path) -> dict:
    """The condition's done.json ({} where it has none)."""
    try:
        return json.loads((root / cond["name"] / "done.json").read_text())
    except (OSError, ValueError):
        return {}


def finished_results(cond: dict, cfg: DictConfig, root: Path) -> dict:
    """A condition's results.json finished at today's fingerprint (its report/ folder, or the committed copy
    beside done.json); one finished at another fingerprint is refused as stale, by name."""
    folder = root / cond["name"]
    found = state(cond, cfg, root)
    if found == "stale":
        commit = done_record(cond, root).get("git_commit") or "an unknown commit"
        raise ConfigError(f"study condition {cond['name']!r} is stale: it finished at {commit} under another config, "
                          "methods or hgd sources than today's; rerun the study (without summarise=true) to recompute it")
    if found == "done":
        return json.loads(_results_path(folder).read_text())
    raise ConfigError(f"study condition {cond['name']!r} has not finished (no {folder / 'done.json'} and results.json): "
                      "run the study without summarise=true")
