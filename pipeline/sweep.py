"""Hydra multirun entry point: `python -m pipeline.sweep -m method=bc,dagger,hgdagger schedule=linear,constant ...`.

Each job is one condition: every stage of its method, for every training seed of
protocol.seeds, in process into its own folder (outputs/hydra/sweeps/<time>/<job>), tracked
as a nested MLflow run under one parent run per sweep. The sweep ends with a summary, one row
per job: mean and 95 % confidence interval over the job's seeds of its final metrics, and its
learning curve (summary.md, summary.json, learning_curves.png beside the job folders).
`python -m pipeline.sweep -m` alone runs the default sweep: one job per method, each over
protocol.seeds (1..5); `protocol.seeds=[1,2]` changes the seeds of every job.
Launchers: joblib on the local cores by default (conf/hydra/launcher/local.yaml);
`hydra/launcher=slurm` (submitit) or `hydra/launcher=ray_cluster` to go past one machine.
Every job's config is checked before any job starts, and a failure (a refused value, a killed
job, a launcher's error) ends as one line with exit status 2 and leaves no MLflow run RUNNING
(pipeline.sweeps.guard). A job's MLflow run starts when the job starts and ends when it ends.
"""

from __future__ import annotations

import io
import json
import os
import traceback
from pathlib import Path
from typing import Any

import hydra
import yaml
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from hgd.errors import HgdError
from hgd.evaluation.plots import learning_curves_figure
from pipeline.base.atomic import write_bytes, write_json, write_text
from pipeline.base.config import check_overrides, flatten, store_schemas, validate
from pipeline.base.errors import fail
from pipeline.studies.engines import local_ray_only
from pipeline.sweeps.job import run_job
from pipeline.base.layout import Layout
from pipeline.tracking.provenance import config_sha256, git_commit
from pipeline.sweeps.guard import Launch, begin, check_jobs, guarded, job_label, record_start, stopping
from pipeline.track import ending, track
from pipeline.tracking.tracker import Tracker

PARENT_ENV = "HGD_MLFLOW_PARENT_RUN"
HEADLINE = ("collision_rate", "departure_rate", "stall_rate", "progress", "bhattacharyya")
SAFETY = ("inside.collision_rate", "outside.collision_rate", "inside.departure_rate", "outside.departure_rate")


def _tracker(cfg: DictConfig) -> Tracker:
    """Sweeps are their own pipeline: their own MLflow experiment beside DVC's."""
    return Tracker(cfg.tracking.uri, f"{cfg.tracking.experiment}-sweep", cfg.tracking.enabled)


class SweepTracking(Callback):
    """Runs in the launching process: creates the MLflow store, experiment and the parent run
    before any job starts (parallel jobs would race on SQLite's first creation), checks every
    job's config, and prints the summary table when every job is done."""

    @stopping
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        launch = Launch(config, Path(config.hydra.sweep.dir))
        begin(launch)  # from here on a failure ends the sweep's runs (pipeline.sweeps.guard.guarded)
        launch.tracker = _tracker(config)
        launch.parent = launch.tracker.start_run(f"sweep {launch.sweep_dir.name}", tags={"pipeline": "sweep"})
        if launch.parent:
            os.environ[PARENT_ENV] = launch.parent
        check_jobs(config)
        ray = OmegaConf.select(config, "hydra.launcher.ray.init", default=None)
        if ray is not None and not ray.get("address") and not os.environ.get("RAY_ADDRESS"):
            local_ray_only()  # the launcher's Ray of its own listens on 127.0.0.1 only (pipeline.studies.engines)

    @stopping
    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        table, summary, curves = summarise(sweep_dir)
        write_text(sweep_dir / "summary.md", table + "\n![learning curves](learning_curves.png)\n")
        write_json(sweep_dir / "summary.json", {"final": summary, "learning_curves": curves})
        # error bars: 95 % CI half-widths across seeds; a group that is just a method is drawn in that method's style
        label = {g: g.removeprefix("method=") if g.startswith("method=") and " " not in g else g for g in curves}
        figure = learning_curves_figure({label[g]: points for g, points in curves.items()}, error="ci95")
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
        write_bytes(sweep_dir / "learning_curves.png", buffer.getvalue())
        print(table)
        tracker = _tracker(config)
        parent = os.environ.get(PARENT_ENV)
        tracker.log_metrics(parent, {f"{g}.{k}.mean": v["mean"] for g, row in summary.items() for k, v in row.items()
                                     if isinstance(v, dict) and v.get("mean") is not None})
        tracker.log_artifact(parent, sweep_dir / "learning_curves.png")
        tracker.log_text(parent, table, "summary.md")
        tracker.end_run(parent)


def _groups(job_dirs: list[Path]) -> dict[Path, str]:
    """Each job's name: the swept overrides (those that differ between jobs)."""
    overrides = {d: dict(o.split("=", 1) for o in yaml.safe_load((d / ".hydra" / "overrides.yaml").read_text()) or [])
                 for d in job_dirs}
    keys = sorted({k for o in overrides.values() for k in o})
    swept = [k for k in keys if len({o.get(k) for o in overrides.values()}) > 1]
    return {d: " ".join(f"{k}={o.get(k)}" for k in swept) or "all" for d, o in overrides.items()}


def summarise(sweep_dir: Path) -> tuple[str, dict, dict]:
    """Per job (one condition, every training seed inside it): mean and 95 % CI over its seeds of
    the final metrics (of its method) and its learning curve."""
    paths = sorted(sweep_dir.glob("*/report/results.json"), key=lambda p: (len(p.parent.parent.name), p.parent.parent.name))
    groups = _groups([p.parent.parent for p in paths])
    summary: dict[str, dict] = {}
    curves: dict[str, list[dict]] = {}
    lines = ["| job | seeds | " + " | ".join(HEADLINE) + " | " + " | ".join(SAFETY) + " |",
             "|---|---|" + "---|" * (len(HEADLINE) + len(SAFETY))]
    for path in paths:
        group = groups[path.parent.parent]
        results = json.loads(path.read_text())
        method = json.loads((path.parent.parent / "job_result.json").read_text())["method"]
        data = results["methods"][method]
        summary[group] = {k: data["final"][k] for k in HEADLINE if k in data["final"]}
        # what eval.tau_multiple changes: safety from P-hat and P-hat' (HG-DAgger's tau)
        safety = results.get("safety") or {}
        summary[group].update({f"{g}.{k}": safety[g][k] for g, k in (c.split(".") for c in SAFETY)
                               if k in safety.get(g, {})})
        curves[group] = data["learning_curve"]
        cells = [_cell(summary[group].get(k)) for k in (*HEADLINE, *SAFETY)]
        lines.append(f"| {group} | {len(results['seeds'])} | " + " | ".join(cells) + " |")
    table = "Sweep summary (mean [95 % CI] over each job's training seeds)\n\n" + "\n".join(lines) + "\n"
    return table, summary, curves


def _cell(s: dict | None) -> str:
    if not s or s.get("mean") is None:
        return "n/a"
    ci = s.get("ci")
    return f"{s['mean']:.4g}" + (f" [{ci[0]:.4g}, {ci[1]:.4g}]" if ci else "")

store_schemas()  # before @hydra.main composes conf/ (and in a launcher's worker, which imports this module)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    hydra_cfg = HydraConfig.get()
    multirun = hydra_cfg.mode.name == "MULTIRUN"
    return run_sweep_job(cfg, Path(hydra_cfg.runtime.output_dir), hydra_cfg.job.num if multirun else 0,
                         list(hydra_cfg.overrides.task), multirun=multirun)


def run_sweep_job(cfg: DictConfig, job_dir: Path, num: int, overrides: list[str], *, multirun: bool) -> float | None:
    """One job: its MLflow run opens now (params, git_commit, config_sha256) and ends with the job, so
    its duration is the job's; a failure ends it FAILED (KILLED on an interrupt) and the job with one
    line naming it (exit 2 for bad input; a bug prints its traceback, exit 1)."""
    label = job_label(num, overrides)
    text = " ".join(overrides)
    tracker, run = None, None
    try:
        check_overrides(cfg, overrides)
        checked = validate(cfg)
        method = checked.method.name
        tags = {"pipeline": "sweep", "method": method, "overrides": text or method}
        tracker = _tracker(checked)
        run = tracker.start_run(f"job {num}: {tags['overrides']}", parent_run_id=os.environ.get(PARENT_ENV) or None,
                                tags={**tags, "job": str(num), "git_commit": git_commit(),
                                      "config_sha256": config_sha256(checked)})
        record_start(job_dir, num, overrides, run)
        tracker.log_params(run, flatten(checked))
        results = run_job(checked, job_dir, show_progress=not multirun)
        write_json(job_dir / "job_result.json", {"method": method, "seeds": list(checked.protocol.seeds),
                                                 "overrides": tags["overrides"]})
        track(checked, Layout(job_dir), tracker, name=f"job {num}: {tags['overrides']}", tags=tags, run_id=run)
    except BaseException as exc:  # the job's run never stays RUNNING
        if tracker is not None and run:
            tracker.set_tags(run, {"error": f"{type(exc).__name__}: {exc}"})
            tracker.end_run(run, ending(exc))
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        if not isinstance(exc, HgdError):
            traceback.print_exc()
        fail(f"{label}: {exc if isinstance(exc, HgdError) else f'{type(exc).__name__}: {exc}'}",
             2 if isinstance(exc, HgdError) else 1)
    rates = [m["final"]["collision_rate"] for k, m in results[f"evaluate-{method}"].items() if k.startswith("seed_")]
    rates = [r for r in rates if isinstance(r, (int, float))]
    return sum(rates) / len(rates) if rates else None


if __name__ == "__main__":
    guarded(main)
