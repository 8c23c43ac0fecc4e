"""One job of a sweep: every stage of one method, in process, into one folder.

The same stage functions that DVC runs as separate commands run here one after
another; each logs into the job's MLflow run with its stage id as key prefix.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from omegaconf import DictConfig

from pipeline import aggregate, compare, evaluate, report, risk, rollout, seed, threshold, train
from pipeline.artifacts import Layout
from pipeline.common import run_stages, stage_id
from pipeline.tracking import Tracker


def job_stages(cfg: DictConfig) -> list[tuple[str, Callable[..., dict], dict]]:
    """(stage id, stage function, its arguments) in DAG order for cfg.method."""
    method = cfg.method.name
    stages: list[tuple[str, Callable[..., dict], dict]] = [
        ("seed", seed.run, {}),
        ("train-0", train.run, {"epoch": 0}),
    ]
    for i in range(1, cfg.protocol.epochs + 1):
        stages += [
            (stage_id("rollout", method, i), rollout.run, {"method": method, "epoch": i}),
            (stage_id("aggregate", method, i), aggregate.run, {"method": method, "epoch": i}),
            (stage_id("train", method, i), train.run, {"method": method, "epoch": i}),
        ]
    if method == "hgdagger":
        stages.append(("threshold", threshold.run, {}))
    stages.append((stage_id("evaluate", method, None), evaluate.run, {"method": method}))
    if method == "hgdagger":
        stages.append(("risk", risk.run, {}))
    stages += [("compare", compare.run, {}), ("report", report.run, {})]
    return stages


def run_job(cfg: DictConfig, root: Path, tracker: Tracker, run_id: str | None, *, show_progress: bool = True) -> dict:
    """Run the job's stages into `root`; returns every stage's metrics by stage id."""
    return run_stages(job_stages(cfg), cfg, Layout(root), tracker, run_id, show_progress=show_progress)
