"""Stage `track`: everything the pipeline wrote, logged to MLflow in one go (python -m pipeline.track).

Stages never talk to MLflow (it costs seconds of start-up per process); this stage reads
their metric files and the report and logs, under one parent run for this reproduction
(tags git_commit, config_sha256, hgd_sha256 and, under `dvc exp run`, dvc_exp):
- a nested run per method and training seed (tags method, seed, git_commit, config_sha256, hgd_sha256; params:
  the resolved config that bears on that method, run_params): its learning curve under
  method-independent keys that say their step is the expert labels (curve/collision_rate_by_labels,
  curve/departure_rate_by_labels, curve/stall_rate_by_labels, curve/progress_by_labels), so selecting
  the runs overlays the methods; its final test-drive figures (final/...); the
  expert's burden while gathering labels (training/labels, training/context_switches_per_km,
  ...); the final novice under the test-time fallback at eval.fallback.tau_multiple
  (fallback/expert/collision_rate, fallback/brake/progress, ...); its per-epoch training
  figures (train/val_mse, step = epoch);
- on the parent: the headline means, the resolved config, report.md and results.json.
An unreachable store warns once and the stage completes (pipeline.tracking.tracker.Tracker).
"""

from __future__ import annotations

import os
import signal
import sys
from functools import partial
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hgd.errors import HgdError
from hgd.evaluation.stats import verdict_word
from pipeline.base.atomic import write_json
from pipeline.base.config import ROOT, flatten, load_params
from pipeline.base.errors import fail
from pipeline.base.layout import Layout
from pipeline.base.json_readers import read_results, read_stage_metrics
from pipeline.stages import made_by
from pipeline.tracking.tracker import Tracker

NUMBER = (int, float)


def _number(v: Any) -> bool:
    return isinstance(v, NUMBER) and not isinstance(v, bool) and v == v and abs(v) != float("inf")


def track(cfg: DictConfig, layout: Layout, tracker: Tracker, *, name: str, tags: dict[str, str],
          parent_run_id: str | None = None, run_id: str | None = None) -> str | None:
    """Log one reproduction (its report's results.json and stage metrics under `layout`) into a new run,
    or into `run_id` where the caller opened it (a sweep job's, started with the job); returns that run's id."""
    results = read_results(layout.report_dir / "results.json")
    provenance = {"git_commit": str(results.get("git_commit", "unknown")),
                  "config_sha256": str(results.get("config_sha256", "")),
                  **({"hgd_sha256": str(results["hgd_sha256"])} if results.get("hgd_sha256") else {})}
    tags = {**tags, **provenance, "seeds": ",".join(map(str, results["seeds"]))}
    if os.environ.get("DVC_EXP_NAME"):
        tags["dvc_exp"] = os.environ["DVC_EXP_NAME"]
    if run_id is None:
        parent = tracker.start_run(name, tags=tags, parent_run_id=parent_run_id)
    else:
        parent = run_id
        tracker.set_tags(parent, tags)
    try:
        if run_id is None:  # a caller that opened the run logged them with it
            tracker.log_params(parent, flatten(cfg))
        tracker.log_text(parent, OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
        headline = {f"{m}/{k}": v["mean"] for m, data in results["methods"].items()
                    for k, v in data.get("final", {}).items() if isinstance(v, dict) and _number(v.get("mean"))}
        tracker.log_metrics(parent, headline)
        for claim, verdict in results.get("claims", {}).items():
            tracker.set_tags(parent, {f"claim.{claim}": verdict_word(verdict)})
        for f in ("report.md", "results.json"):
            tracker.log_artifact(parent, layout.report_dir / f, "report")
        for m, data in results["methods"].items():
            for i, seed in enumerate(results["seeds"]):
                seed_run(tracker, parent, layout, m, int(seed), i, data, cfg, tags=provenance)
    except BaseException as exc:
        tracker.set_tags(parent, {"error": f"{type(exc).__name__}: {exc}"})
        tracker.end_run(parent, ending(exc))
        raise
    tracker.end_run(parent)
    return parent


class Terminated(BaseException):
    """SIGTERM, raised so that every open run ends (KILLED) before the process does."""


def ending(exc: BaseException) -> str:
    """The MLflow status of a run that `exc` ended: KILLED for an interrupt or a SIGTERM, else FAILED."""
    return "KILLED" if isinstance(exc, (KeyboardInterrupt, Terminated)) else "FAILED"


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated(f"signal {signum}")


def seed_run(tracker: Tracker, parent: str | None, layout: Layout, method: str, seed: int, index: int,
             data: dict, cfg: DictConfig, *, name: str | None = None, tags: dict[str, str] | None = None,
             params: dict[str, Any] | None = None) -> None:
    """One method and training seed as a run under `parent` (index: the seed's place in results.json's
    per-seed lists; data: results.json's methods.<method>): its curve, final figures, burden, fallback
    and per-epoch training figures; params: run_params and `params`; `tags` added (provenance, the
    study's condition)."""
    run = tracker.start_run(name or f"{method} seed {seed}", tags={"method": method, "seed": str(seed), **(tags or {})},
                            parent_run_id=parent)
    try:
        tracker.log_params(run, {**run_params(cfg, method), **(params or {})})
        tracker.log_metric_series(run, _seed_points(layout, method, seed, index, data, cfg))
    except BaseException as exc:  # a run never stays RUNNING
        tracker.end_run(run, ending(exc))
        raise
    tracker.end_run(run)


def run_params(cfg: DictConfig, method: str) -> dict[str, Any]:
    """The resolved config as one method's run's params: every key but where it is logged (tracking.*),
    the training seed (a tag), the sweep's method choice (method.*) and the other methods' settings."""
    def kept(key: str) -> bool:
        head, _, rest = key.partition(".")
        return head not in ("tracking", "seed", "method") and (head != "methods" or rest.startswith(f"{method}."))

    return {k: v for k, v in flatten(cfg).items() if kept(k)}


def _seed_points(layout: Layout, method: str, seed: int, index: int, data: dict, cfg: DictConfig) -> list[tuple]:
    points = []
    curves = data.get("learning_curves") or []
    for p in (curves[index] if index < len(curves) else []):
        points += [(f"curve/{k}_by_labels", p[k], int(p["labels"]))  # step: expert labels (the name says so)
                   for k in ("collision_rate", "departure_rate", "stall_rate", "progress") if _number(p.get(k))]
    fallback = data.get("fallback") or {}
    sections = [("final", data.get("final", {})), ("training", data.get("training", {}))]  # training: the burden
    sections.append(("training/takeovers_by_cause", data.get("training", {}).get("takeovers_by_cause", {})))
    sections += [(f"fallback/{name}", fallback[name]["at_multiple"]) for name in ("brake", "expert") if name in fallback]
    for prefix, summaries in sections:
        for k, v in summaries.items():
            if isinstance(v, dict) and index < len(v.get("per_seed") or []) and _number(v["per_seed"][index]):
                points.append((f"{prefix}/{k}", v["per_seed"][index], 0))
    for i in range(0, cfg.protocol.epochs + 1):
        path = layout.metrics(f"train-{method}-{i}" if i else "train-0")
        if path.exists():
            m = read_stage_metrics(path, partial(made_by, "novices", method if i else None, i)).get(f"seed_{seed}", {})
            points += [(f"train/{k}", m[k], i) for k in ("val_mse", "epochs_run", "labels") if _number(m.get(k))]
    return points


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        cfg = load_params(overrides=argv)
        layout = Layout(ROOT / "outputs")
        tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment, cfg.tracking.enabled)
        commit = ""
        results_path = layout.report_dir / "results.json"
        if results_path.exists():
            commit = str(read_results(results_path).get("git_commit", ""))[:8]
        signal.signal(signal.SIGTERM, _terminate)
        run = track(cfg, layout, tracker, name=f"dvc repro {commit}".strip(), tags={"pipeline": "dvc"})
        # the stage's DVC output: which run it logged where (a fresh clone has none, so it logs there too)
        write_json(layout.tracking_record, {"run_id": run, "uri": cfg.tracking.uri, "experiment": cfg.tracking.experiment,
                                            "enabled": bool(cfg.tracking.enabled)})
    except HgdError as exc:
        fail(exc)
    print(f"track: MLflow run {run or '(tracking off)'} in experiment {cfg.tracking.experiment!r} at {cfg.tracking.uri}")


if __name__ == "__main__":
    main()
