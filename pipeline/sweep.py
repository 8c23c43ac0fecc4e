"""Hydra multirun entry point: `python -m pipeline.sweep -m method=bc,dagger,hgdagger seed=1,2,3 ...`.

Each job runs every stage of its method in process into its own folder
(outputs/hydra/sweeps/<time>/<job>), as a nested MLflow run under one parent run per
sweep. The sweep ends with a summary across jobs that differ only by seed: mean and
95 % confidence interval of the final metrics, and the learning curves with their
intervals (summary.md, summary.json, learning_curves.png beside the job folders).
`python -m pipeline.sweep -m` alone runs the default sweep: 3 methods x seeds 1, 2, 3.
Launchers: joblib on the local cores by default (conf/hydra/launcher/local.yaml);
`hydra/launcher=slurm` (submitit) or `hydra/launcher=ray` to go past one machine.
"""

from __future__ import annotations

import io
import json
import os
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import hydra
import yaml
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from hgd.errors import HgdError
from hgd.evaluation.metrics import confidence_interval
from hgd.evaluation.plots import learning_curves_figure
from pipeline.artifacts import write_bytes, write_json, write_text
from pipeline.config import flatten, validate
from pipeline.job import run_job
from pipeline.tracking import Tracker

PARENT_ENV = "HGD_MLFLOW_PARENT_RUN"
HEADLINE = ("collision_rate", "departure_rate", "bhattacharyya")


def _tracker(cfg: DictConfig) -> Tracker:
    """Sweeps are their own pipeline: their own MLflow experiment beside DVC's."""
    return Tracker(cfg.tracking.uri, f"{cfg.tracking.experiment}-sweep", cfg.tracking.enabled)


class SweepTracking(Callback):
    """Runs in the launching process: creates the MLflow store, experiment and the parent run
    before any job starts (parallel jobs would race on SQLite's first creation), and prints
    the summary table when every job is done."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        tracker = _tracker(config)
        run_id = tracker.start_run(f"sweep {Path(config.hydra.sweep.dir).name}", tags={"pipeline": "sweep"})
        if run_id:
            os.environ[PARENT_ENV] = run_id

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        table, summary, curves = summarise(sweep_dir)
        write_text(sweep_dir / "summary.md", table + "\n![learning curves](learning_curves.png)\n")
        write_json(sweep_dir / "summary.json", {"final": summary, "learning_curves": curves})
        # error bars: 95 % CI half-widths across seeds, in the figure's error-bar slots
        # a group that is just a method is drawn in that method's style
        label = {g: g.removeprefix("method=") if g.startswith("method=") and " " not in g else g for g in curves}
        figure = learning_curves_figure({label[g]: [{**p, **{f"{k}_se": p[f"{k}_ci95"] for k in ("collision_rate", "departure_rate")}}
                                                    for p in points] for g, points in curves.items()})
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
        write_bytes(sweep_dir / "learning_curves.png", buffer.getvalue())
        print(table)
        tracker = _tracker(config)
        parent = os.environ.get(PARENT_ENV)
        tracker.log_metrics(parent, {f"{g}.{k}.mean": v["mean"] for g, row in summary.items() for k, v in row.items()})
        tracker.log_artifact(parent, sweep_dir / "learning_curves.png")
        tracker.log_text(parent, table, "summary.md")
        tracker.end_run(parent)


def _groups(job_dirs: list[Path]) -> dict[Path, str]:
    """Each job's group: the swept overrides (those that differ between jobs) except the
    seed, so the seeds of a group are its replicates."""
    overrides = {d: dict(o.split("=", 1) for o in yaml.safe_load((d / ".hydra" / "overrides.yaml").read_text()) or [])
                 for d in job_dirs}
    keys = sorted({k for o in overrides.values() for k in o})
    swept = [k for k in keys if k != "seed" and len({o.get(k) for o in overrides.values()}) > 1]
    return {d: " ".join(f"{k}={o.get(k)}" for k in swept) or "all" for d, o in overrides.items()}


def _mean_ci(xs: list[float]) -> dict[str, float]:
    mean = sum(xs) / len(xs)
    low, high = confidence_interval(xs) if len(xs) > 1 else (mean, mean)
    return {"mean": mean, "ci_low": float(low), "ci_high": float(high), "n": len(xs)}


def summarise(sweep_dir: Path) -> tuple[str, dict, dict]:
    """Mean and 95 % CI over the seeds of each group of jobs: final metrics and learning curves."""
    finals: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    curves: dict[str, list[list[dict]]] = defaultdict(list)
    paths = sorted(sweep_dir.glob("*/job_result.json"))
    groups = _groups([p.parent for p in paths])
    for path in paths:
        group = groups[path.parent]
        result = json.loads(path.read_text())
        for key in HEADLINE:
            if result["final"].get(key) is not None:
                finals[group][key].append(float(result["final"][key]))
        report = json.loads((path.parent / "report" / "results.json").read_text())
        curves[group].append(report["methods"][result["method"]]["learning_curve"])
    summary: dict[str, dict] = {}
    lines = ["| jobs (all seeds) | n | " + " | ".join(HEADLINE) + " |", "|---|---|" + "---|" * len(HEADLINE)]
    for group in sorted(finals):
        summary[group] = {key: _mean_ci(xs) for key, xs in finals[group].items() if xs}
        cells = [f"{summary[group][k]['mean']:.4g} [{summary[group][k]['ci_low']:.4g}, {summary[group][k]['ci_high']:.4g}]"
                 if k in summary[group] else "n/a" for k in HEADLINE]
        lines.append(f"| {group} | {len(curves[group])} | " + " | ".join(cells) + " |")
    # learning curves across seeds: epoch by epoch, mean labels and mean rate +- CI half-width
    mean_curves: dict[str, list[dict]] = {}
    for group, runs in curves.items():
        points = []
        for epoch in range(min(len(r) for r in runs)):
            point: dict[str, float] = {"labels": sum(r[epoch]["labels"] for r in runs) / len(runs)}
            for key in ("collision_rate", "departure_rate"):
                stats = _mean_ci([r[epoch][key] for r in runs if r[epoch][key] is not None] or [float("nan")])
                point[key], point[f"{key}_ci95"] = stats["mean"], (stats["ci_high"] - stats["ci_low"]) / 2
            points.append(point)
        mean_curves[group] = points
    table = "Sweep summary (mean [95 % CI] over seeds)\n\n" + "\n".join(lines) + "\n"
    return table, summary, mean_curves


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    try:
        checked = validate(cfg)
    except HgdError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    job_dir = Path(HydraConfig.get().runtime.output_dir)
    tracker = _tracker(checked)
    choices = HydraConfig.get().runtime.choices
    run_id = tracker.start_run(
        f"{checked.method.name} seed={checked.seed} job={HydraConfig.get().job.num if HydraConfig.get().mode.name == 'MULTIRUN' else 0}",
        tags={"pipeline": "sweep", "method": checked.method.name, "schedule": str(choices.get("schedule"))},
        parent_run_id=os.environ.get(PARENT_ENV),
    )
    tracker.log_params(run_id, flatten(checked))
    tracker.log_text(run_id, OmegaConf.to_yaml(checked), "config.yaml")
    results = run_job(checked, job_dir, tracker, run_id, show_progress=HydraConfig.get().mode.name != "MULTIRUN")
    final = results[f"evaluate-{checked.method.name}"]["final"]
    final = {**final, "bhattacharyya": results["compare"].get(checked.method.name)}
    write_json(job_dir / "job_result.json", {"method": checked.method.name, "seed": checked.seed, "final": final})
    tracker.log_artifact(run_id, job_dir / "report" / "report.md")
    tracker.end_run(run_id)
    return final.get("collision_rate")


if __name__ == "__main__":
    main()
