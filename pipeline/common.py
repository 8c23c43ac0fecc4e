"""What every stage shares: its context, its command line, progress bars, metrics files."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from hgd.errors import HgdError
from pipeline.artifacts import Layout, write_json
from pipeline.config import ROOT, flatten, load_params
from pipeline.tracking import Tracker


@dataclass
class StageContext:
    cfg: DictConfig
    layout: Layout
    tracker: Tracker
    run_id: str | None = None  # the MLflow run this stage logs into
    show_progress: bool = True
    metric_prefix: str = ""  # sweeps log every stage into one job run, keys prefixed by stage
    series: list[tuple[str, float, int]] = field(default_factory=list)

    @contextmanager
    def progress(self, total: int, desc: str, unit: str = "label") -> Iterator[tqdm]:
        bar = tqdm(total=total, desc=desc, unit=unit, disable=not self.show_progress, leave=False,
                   dynamic_ncols=True, file=sys.stderr)
        try:
            yield bar
        finally:
            bar.close()

    def log_series(self, key: str, value: float, step: int) -> None:
        """A point of a curve (e.g. a learning curve with step = expert labels), for MLflow."""
        self.tracker.log_metric_series(self.run_id, [(self.metric_prefix + key, value, step)])


def label_progress(bar: tqdm) -> Callable[[int, int], None]:
    """A rollout progress callback (labels, steps) drawing labels on the bar, steps beside it."""
    def update(labels: int, steps: int) -> None:
        bar.update(labels - bar.n)
        bar.set_postfix(steps=steps, refresh=False)
    return update


def flat_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat_metrics(v, key + "."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[key] = v
    return out


def stage_id(name: str, method: str | None, epoch: int | None) -> str:
    return "-".join(str(p) for p in (name, method, epoch) if p is not None)


def run_stage(
    name: str, fn: Callable[..., dict], argv: list[str] | None = None, *,
    takes: tuple[str, ...] = (), optional: tuple[str, ...] = (),
) -> dict:
    """The command line of a stage: `python -m pipeline.<name> [method=M] [epoch=I] [key=value ...]`.

    Reads params.yaml (the composition DVC tracks) with the overrides, runs the stage
    into outputs/, writes outputs/metrics/<stage>.json and logs to MLflow.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    stage_args: dict[str, Any] = {}
    overrides = []
    try:
        for arg in argv:
            key, _, value = arg.partition("=")
            if key in takes or key in optional:
                if key == "epoch" and not value.isdigit():
                    raise HgdError(f"epoch must be a non-negative integer, got {value!r}")
                stage_args[key] = int(value) if key == "epoch" else value
            else:
                overrides.append(arg)
        missing = [k for k in takes if k not in stage_args]
        if missing:
            raise HgdError(f"pipeline.{name} needs {' '.join(f'{k}=...' for k in missing)}")
        if "method" in stage_args:
            overrides.append(f"method.name={stage_args['method']}")
        cfg = load_params(overrides=overrides)
    except HgdError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    sid = stage_id(name, stage_args.get("method"), stage_args.get("epoch"))
    tags = {"stage": name, "pipeline": "dvc", **{k: str(v) for k, v in stage_args.items()}}
    return run_tracked(cfg, Layout(ROOT / "outputs"), [(sid, fn, stage_args)], sid, tags, prefix_keys=False)[sid]


def run_tracked(
    cfg: DictConfig, layout: Layout, stages: list[tuple[str, Callable[..., dict], dict]], run_name: str,
    tags: dict[str, str], *, prefix_keys: bool = True, show_progress: bool = True,
) -> dict[str, dict]:
    """A command line's stages in one MLflow run (params, resolved config, metrics), each ending
    with its summary line; bad input ends the command with its message and exit status 2."""
    tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment, cfg.tracking.enabled)
    run_id = tracker.start_run(run_name, tags=tags)
    tracker.log_params(run_id, flatten(cfg))
    tracker.log_text(run_id, OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
    try:
        results = run_stages(stages, cfg, layout, tracker, run_id, prefix_keys=prefix_keys, show_progress=show_progress,
                             on_done=lambda sid, metrics: print(summary_line(sid, metrics)))
    except HgdError as exc:
        tracker.end_run(run_id, "FAILED")
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    tracker.end_run(run_id)
    return results


def run_stages(
    stages: list[tuple[str, Callable[..., dict], dict]], cfg: DictConfig, layout: Layout, tracker: Tracker,
    run_id: str | None, *, show_progress: bool = True, prefix_keys: bool = True,
    on_done: Callable[[str, dict], None] | None = None,
) -> dict[str, dict]:
    """Run stages one after another, all logging into `run_id` (keys prefixed by the stage id
    when several share a run); each stage's metrics, with its wall time, go to
    layout.metrics(stage id)."""
    results: dict[str, dict] = {}
    for sid, fn, kwargs in stages:
        prefix = f"{sid}/" if prefix_keys else ""
        ctx = StageContext(cfg, layout, tracker, run_id, show_progress=show_progress, metric_prefix=prefix)
        start = time.perf_counter()
        metrics = fn(ctx, **kwargs)
        metrics["wall_time_s"] = round(time.perf_counter() - start, 3)
        write_json(layout.metrics(sid), metrics)
        tracker.log_metrics(run_id, flat_metrics(metrics, prefix=prefix))
        results[sid] = metrics
        if on_done is not None:
            on_done(sid, metrics)
    return results


def summary_line(sid: str, metrics: dict) -> str:
    """The one-line summary a stage ends with."""
    return f"{sid}: " + ", ".join(f"{k}={_short(v)}" for k, v in metrics.items() if not isinstance(v, (dict, list)))


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def relative(path: Path) -> str:
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)
