"""One job of a sweep: every stage of one method, in process, into one folder.

The same stage functions that DVC runs as separate commands run here one after another
in pipeline.plan's order, each over every training seed of protocol.seeds.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from hgd.algorithms.methods import method as get_method
from pipeline import aggregate, compare, evaluate, fallback, report, risk, rollout, seed, threshold, train
from pipeline.artifacts import Layout
from pipeline.common import Stage, run_stages, stage_id
from pipeline.plan import epochs_of

EPOCH_FUNCTIONS = {"rollout": rollout.run, "aggregate": aggregate.run, "train": train.run}


def epoch_stages(method: str, epoch: int, names: tuple[str, ...] = tuple(EPOCH_FUNCTIONS)) -> list[Stage]:
    """Epoch `epoch` of `method`: its rollout, aggregate and train stages (or those named)."""
    return [(stage_id(n, method, epoch), EPOCH_FUNCTIONS[n], {"method": method, "epoch": epoch}) for n in names]


def job_stages(cfg: DictConfig, methods: tuple[str, ...] | None = None) -> list[Stage]:
    """(stage id, stage function, its arguments) in DAG order for `methods` (default: cfg.method)."""
    methods = methods or (cfg.method.name,)
    stages: list[Stage] = [("seed", seed.run, {}), ("train-0", train.run, {"epoch": 0})]
    for m, i in epochs_of(cfg.protocol.epochs, methods):
        stages += epoch_stages(m, i)
    fits_tau = any(get_method(m).fits_tau for m in methods)
    if fits_tau:
        stages.append(("threshold", threshold.run, {}))
    stages += [(stage_id("evaluate", m, None), evaluate.run, {"method": m}) for m in methods]
    if fits_tau:  # tau's meaning, and the fallback it gates at test time
        stages.append(("risk", risk.run, {}))
        stages += [(stage_id("fallback", m, None), fallback.run, {"method": m}) for m in methods]
    stages += [("compare", compare.run, {}), ("report", report.run, {})]
    return stages


def run_job(cfg: DictConfig, root: Path, *, show_progress: bool = True) -> dict:
    """Run the job's stages into `root`; returns every stage's metrics by stage id."""
    return run_stages(job_stages(cfg), cfg, Layout(root), show_progress=show_progress)
