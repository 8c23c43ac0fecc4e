"""Stage `report`: every table and figure over the training seeds, beside the paper's numbers,
with a verdict per claim (python -m pipeline.report).

Writes outputs/report/report.md (opening with a written summary of the verdicts), its PNG
figures, results.json (pipeline.reporting.results) and config.yaml; outputs/metrics/report.json is the
headline (final figures per method, mean over seeds) for `dvc metrics show`.
"""

from __future__ import annotations

import io
import math
from functools import partial

from omegaconf import OmegaConf

from hgd.algorithms.methods import display_name
from hgd.evaluation.config import paper_results
from hgd.evaluation.plots import (
    classification_figure,
    fallback_figure,
    learning_curves_figure,
    risk_maps_figure,
    safety_figure,
    trajectories_figure,
)
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json, write_text
from pipeline.runner import StageContext, run_stage
from pipeline.base.config import ROOT
from pipeline.tracking.provenance import config_sha256, git_commit, science_sha256
from pipeline.base.readers import read_json, read_records
from pipeline.reporting.render import REFERENCE, TRAJECTORY_LAYOUTS, render
from pipeline.reporting.results import gather
from pipeline.base.riskmaps import read_risk_map
from pipeline.stages import made_by

HEADLINE = ("collision_rate", "departure_rate", "stall_rate", "progress", "bhattacharyya")


def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    out = layout.report_dir
    results = gather(cfg, layout)
    resolved = OmegaConf.to_yaml(cfg, resolve=True)
    results["git_commit"] = git_commit()
    results["hgd_sha256"] = science_sha256()  # hgd now; under dvc repro every upstream stage ran at it (deps: hgd)
    results["config_sha256"] = config_sha256(cfg)
    results["layout_seed"] = cfg.eval.layout_seed

    def save(fig, name: str) -> str:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
        write_bytes(out / name, buffer.getvalue())
        return name

    curves = {m: d["learning_curve"] for m, d in results["methods"].items()}
    figures = {"curves": save(learning_curves_figure(curves, error="ci95"), "learning_curves.png")}
    first = layout.for_seed(results["seeds"][0])  # per-seed figures show the first training seed
    world = C.world(cfg)
    figures["trajectories"] = save(trajectories_figure(
        {m: read_records(first.evaluation(m) / "drives.npz", partial(made_by, "evaluation", m))
         for m in results["methods"]}, world, expert=read_records(first.expert_drives, partial(made_by, "compare")),
        expert_name=REFERENCE["human"], layouts=TRAJECTORY_LAYOUTS), "trajectories.png")
    if "safety" in results:
        means = {g: {k: math.nan if v["mean"] is None else v["mean"] for k, v in results["safety"][g].items()}
                 for g in ("inside", "outside")}
        figures["safety"] = save(safety_figure(means, paper_results()["safety"]), "safety.png")
    if (first.risk_dir / "riskmap.npz").exists():
        sweep = read_json(first.risk_dir / "classification.json", partial(made_by, "risk"), types={"tau": float})
        tau = sweep["tau"]
        example = read_risk_map(first.risk_dir / "riskmap.npz", world, partial(made_by, "risk"))
        figures["risk"] = save(risk_maps_figure([("3τ", example, 3 * tau), ("τ", example, tau), ("τ/3", example, tau / 3)]),
                               "risk_maps.png")
        figures["classification"] = save(classification_figure(sweep, tau), "classification.png")
    fallback = {m: {f: d["fallback"][f]["curve"] for f in ("expert", "brake")}
                for m, d in results["methods"].items() if "fallback" in d}
    if fallback:
        figures["fallback"] = save(fallback_figure(fallback), "fallback.png")
    for m, d in results["methods"].items():  # dvc plots: one file (so one colour) per method, named by it
        write_json(out / "curves" / f"{display_name(m)}.json",
                   [{"labels": p["labels"], **{k: p.get(k) for k in ("collision_rate", "departure_rate", "progress")}}
                    for p in d["learning_curve"]])
    main_job = layout.root.resolve() == (ROOT / "outputs").resolve()  # the DVC main job, not a sweep job or a condition
    write_text(out / "report.md", render(results, paper_results(), figures, cfg, main_job=main_job))
    write_json(out / "results.json", results)
    write_text(out / "config.yaml", resolved)
    headline = {m: {k: d["final"][k]["mean"] for k in HEADLINE if k in d["final"]} for m, d in results["methods"].items()}
    headline["claims"] = {k: v.get("holds") for k, v in results["claims"].items()}
    write_json(layout.metrics("report"), headline)
    return {f"{m}.{k}": v for m, row in headline.items() if m != "claims" for k, v in row.items()}


run.across_seeds = True  # one report over every seed's artifacts


if __name__ == "__main__":
    run_stage("report", run)
