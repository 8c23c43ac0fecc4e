"""The condition study in MLflow: one parent run per study, a child run per condition x method x seed.

The launching process opens the parent run (experiment `<tracking.experiment>-study`, tags
`pipeline=study` and `study=<spec name>`) before any unit starts: that first contact creates a
SQLite store and the experiment in one process (parallel workers would race on SQLite's first
creation, as the sweep's callback avoids too), and refuses an unreachable store or server by name.
Its id goes to every unit as plain data (no environment variable: a Ray or SLURM worker sees none
of the launcher's), and to <out>/mlflow_run.json, so a rerun of the same study (same spec, seeds
and conditions, same store) resumes the same parent run.

Each unit logs its own runs when its condition is finished (pipeline.track.seed_run: curve, final
figures, burden, training figures), tagged condition, overrides, its factor levels, git_commit,
config_sha256, method, seed and `unit` (condition/method/seed_S), with the condition's config that
bears on the method as params (pipeline.track.run_params). Logging is idempotent: a unit's finished run is not logged again, and a run that a killed
worker left unfinished is deleted and logged afresh, so every unit is in MLflow once.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from omegaconf import DictConfig

from pipeline.base.atomic import write_json
from pipeline.base.layout import Layout
from pipeline.track import seed_run
from pipeline.tracking.tracker import Tracker

RECORD = "mlflow_run.json"  # beside study.json: the parent run a rerun resumes


@dataclasses.dataclass(frozen=True)
class StudyRun:
    uri: str  # absolute (a worker's working folder is not the launcher's)
    experiment: str
    run_id: str
    study: str  # the spec's name

    def tracker(self) -> Tracker:
        return Tracker(self.uri, self.experiment)


def absolute_uri(uri: str) -> str:
    """A relative SQLite path (sqlite:///outputs/mlflow.db) made absolute from this process's folder."""
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        return "sqlite:///" + str(Path(uri.removeprefix("sqlite:///")).resolve())
    return uri


def connect(tracking: DictConfig) -> Tracker:
    """The study's tracker, connected now: an unreachable store is a ConfigError naming tracking.uri."""
    tracker = Tracker(absolute_uri(tracking.uri), f"{tracking.experiment}-study", bool(tracking.enabled))
    tracker.require("tracking.uri")
    return tracker


def open_study_run(tracker: Tracker, root: Path, study: str, key: str, tags: dict[str, str]) -> StudyRun | None:
    """The study's parent run: the one recorded in root/mlflow_run.json for the same key and store, else a new one."""
    if not tracker.enabled:
        return None
    record = root / RECORD
    try:
        saved = json.loads(record.read_text())
    except (OSError, ValueError):
        saved = {}
    same = isinstance(saved, dict) and saved.get("key") == key and saved.get("uri") == tracker.uri \
        and saved.get("experiment") == tracker.experiment
    if same and tracker.reopen(str(saved.get("run_id"))):
        print(f"study: resuming MLflow run {saved['run_id']}", flush=True)
        return StudyRun(tracker.uri, tracker.experiment, str(saved["run_id"]), study)
    run_id = tracker.start_run(f"study {study}", tags={"pipeline": "study", "study": study, **tags})
    if run_id is None:
        return None
    write_json(record, {"run_id": run_id, "uri": tracker.uri, "experiment": tracker.experiment, "key": key})
    return StudyRun(tracker.uri, tracker.experiment, run_id, study)


def unit_key(condition: str, method: str, seed: int) -> str:
    return f"{condition}/{method}/seed_{seed}"


def log_unit(run: StudyRun, cond: dict, cfg: DictConfig, layout: Layout, results: dict) -> None:
    """The condition's child runs under the study's run, one per method and training seed, each once."""
    tracker = run.tracker()
    config_hash = str(results.get("config_sha256", ""))
    kept: set[str] = set()
    for found in tracker.search(f"tags.mlflow.parentRunId = '{run.run_id}' and tags.condition = '{cond['name']}'"):
        key, tags = found.data.tags.get("unit"), found.data.tags
        if found.info.status == "FINISHED" and key not in kept and tags.get("config_sha256") == config_hash:
            kept.add(key)
        else:  # left unfinished by a killed worker (or logged twice, or of another config): logged afresh below
            tracker.delete_run(found.info.run_id)
    tags = {"study": run.study, "condition": cond["name"], "overrides": " ".join(cond["overrides"]) or "(main job)",
            "git_commit": str(results.get("git_commit", "unknown")), "config_sha256": config_hash,
            **({"hgd_sha256": str(results["hgd_sha256"])} if results.get("hgd_sha256") else {}),
            **{f"factor.{f}": level for f, level in (cond.get("levels") or {}).items()}}
    for method, data in results["methods"].items():
        for index, seed in enumerate(results["seeds"]):
            key = unit_key(cond["name"], method, int(seed))
            if key not in kept:
                seed_run(tracker, run.run_id, layout, method, int(seed), index, data, cfg,
                         name=f"{cond['name']} {method} seed {seed}", tags={**tags, "unit": key})


def close_study_run(run: StudyRun | None, root: Path, study: dict, text: str, status: str = "FINISHED") -> None:
    """The parent run's summary (claim counts, study.md, study.json) and its end."""
    if run is None:
        return
    tracker = run.tracker()
    if status == "FINISHED":
        tracker.log_metrics(run.run_id, {"conditions": len(study["conditions"]), "seeds": len(study["seeds"])})
        tracker.log_text(run.run_id, text, "study.md")
        for name in ("study.json", "study.png"):
            tracker.log_artifact(run.run_id, root / name, "study")
    tracker.end_run(run.run_id, status)
