"""Hydra multirun entry point: `python -m pipeline.sweep -m method=bc,dagger,hgdagger seed=1,2,3 ...`.

Each job runs every stage of its method in process into its own folder
(outputs/hydra/sweeps/<time>/<job>), as a nested MLflow run under one parent run per
sweep. The sweep ends with a summary table across jobs: mean and 95 % confidence
interval of the headline metrics per method (summary.md beside the job folders).
Launchers: joblib on the local cores by default (conf/hydra/launcher/local.yaml);
`hydra/launcher=slurm` (submitit) or `hydra/launcher=ray` to go past one machine.
"""

from __future__ import annotations

import json
import os
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from hgd.errors import HgdError
from hgd.evaluation.metrics import confidence_interval
from pipeline.artifacts import write_json, write_text
from pipeline.config import flatten, validate
from pipeline.job import run_job
from pipeline.tracking import Tracker

PARENT_ENV = "HGD_MLFLOW_PARENT_RUN"
HEADLINE = ("collision_rate", "departure_rate", "bhattacharyya")


def _tracker(cfg: DictConfig) -> Tracker:
    return Tracker(cfg.tracking.uri, cfg.tracking.experiment, cfg.tracking.enabled)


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
        table, summary = summarise(sweep_dir)
        write_text(sweep_dir / "summary.md", table)
        write_json(sweep_dir / "summary.json", summary)
        print(table)
        tracker = _tracker(config)
        parent = os.environ.get(PARENT_ENV)
        tracker.log_metrics(parent, {f"{m}.{k}.mean": v["mean"] for m, row in summary.items() for k, v in row.items()})
        tracker.log_text(parent, table, "summary.md")
        tracker.end_run(parent)


def summarise(sweep_dir: Path) -> tuple[str, dict]:
    """Mean and 95 % CI over jobs (e.g. training seeds) of each method's final metrics."""
    values: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted(sweep_dir.glob("*/job_result.json")):
        result = json.loads(path.read_text())
        for key in HEADLINE:
            value = result["final"].get(key)
            if value is not None:
                values[result["method"]][key].append(float(value))
    summary: dict[str, dict[str, dict[str, float]]] = {}
    lines = ["| method | jobs | " + " | ".join(HEADLINE) + " |", "|---|---|" + "---|" * len(HEADLINE)]
    for method, row in sorted(values.items()):
        summary[method] = {}
        cells = []
        for key in HEADLINE:
            xs = row.get(key, [])
            if not xs:
                cells.append("n/a")
                continue
            low, high = confidence_interval(xs) if len(xs) > 1 else (xs[0], xs[0])
            mean = sum(xs) / len(xs)
            summary[method][key] = {"mean": mean, "ci_low": float(low), "ci_high": float(high), "n": len(xs)}
            cells.append(f"{mean:.4g} [{low:.4g}, {high:.4g}]")
        jobs = max(len(v) for v in row.values())
        lines.append(f"| {method} | {jobs} | " + " | ".join(cells) + " |")
    return "Sweep summary (mean [95 % CI] over jobs)\n\n" + "\n".join(lines) + "\n", summary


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
