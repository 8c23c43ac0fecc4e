"""One job of a sweep: every stage of one method, in process, into one folder.

The same stage functions that DVC runs as separate commands run here one after another in the
stage table's order (pipeline.stages), each over every training seed of protocol.seeds.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from pipeline.runner import StageRun, run_stages
from pipeline.base.layout import Layout
from pipeline.stages import job_stages as planned


def job_stages(cfg: DictConfig, methods: tuple[str, ...] | None = None) -> list[StageRun]:
    """(stage id, stage function, its arguments) in the table's order for `methods` (default: cfg.method)."""
    return planned(methods or (cfg.method.name,), cfg.protocol.epochs)


def run_job(cfg: DictConfig, root: Path, *, show_progress: bool = True) -> dict:
    """Run the job's stages into `root`; returns every stage's metrics by stage id."""
    return run_stages(job_stages(cfg), cfg, Layout(root), show_progress=show_progress)
