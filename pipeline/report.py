"""Stage `report`: every table and figure, beside the paper's numbers (python -m pipeline.report).

Writes outputs/report/report.md with its PNG figures and results.json (headline
figures; schema in the evaluation issue), and logs every number to MLflow.
"""

from __future__ import annotations

import hashlib
import io
import math
import subprocess
from typing import Any

from omegaconf import OmegaConf

from hgd.algorithms.gates import METHODS
from hgd.algorithms.records import Records
from hgd.evaluation.config import paper_results
from hgd.evaluation.plots import (
    classification_figure,
    learning_curves_figure,
    risk_maps_figure,
    safety_figure,
    trajectories_figure,
)
from hgd.evaluation.safety import ratio
from pipeline import config as C
from pipeline.artifacts import (
    read_drives,
    read_json,
    read_records,
    read_risk_map,
    write_bytes,
    write_json,
    write_text,
)
from pipeline.common import StageContext, flat_metrics, run_stage
from pipeline.config import ROOT

NAMES = {"bc": "Behavioural cloning", "dagger": "DAgger", "hgdagger": "HG-DAgger"}
FINAL_KEYS = ("collisions", "collision_rate", "departures", "departure_rate")
SAFETY_KEYS = ("n", "collision_rate", "departure_rate", "departure_duration_s")
SCORES = ("micro_f1", "macro_f1", "balanced_accuracy", "free_f1", "occupied_f1")


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.4g}"
    return str(value)


def table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def nulls_to_nan(value: Any) -> Any:
    """JSON stores NaN as null (pipeline.artifacts.write_json); numbers become NaN again here."""
    if value is None:
        return math.nan
    if isinstance(value, dict):
        return {k: nulls_to_nan(v) for k, v in value.items()}
    return value


def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, epochs = C.world(cfg), C.protocol(cfg).epochs
    paper = paper_results()
    out = layout.report_dir
    methods = [m for m in METHODS if (layout.evaluation(m) / "final.json").exists()]
    if not methods:
        read_json(layout.evaluation("hgdagger") / "final.json", "evaluate")  # raises: says which stage to run
    compare = read_json(layout.compare, "compare")
    has_risk = (layout.risk_dir / "safety.json").exists()

    def save(fig, name: str) -> str:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
        write_bytes(out / name, buffer.getvalue())
        return name

    results: dict[str, Any] = {"methods": {}, "seeds": {"seed": cfg.seed, "layout_seed": cfg.eval.layout_seed}}
    curves = {}
    for m in methods:
        curve = read_json(layout.evaluation(m) / "curve.json", f"evaluate (method={m})")
        final = read_json(layout.evaluation(m) / "final.json", f"evaluate (method={m})")
        curves[m] = curve
        results["methods"][m] = {
            "learning_curve": [{k: p[k] for k in ("labels", "collision_rate", "departure_rate",
                                                  "collision_rate_se", "departure_rate_se")} for p in curve],
            "final": {**{k: final[k] for k in FINAL_KEYS}, "bhattacharyya": compare.get(m), "metres": final["metres"]},
        }
    # training-time safety: what happened while each method gathered its labels
    training = {}
    for m in methods:
        rollouts = Records.concatenate([read_records(layout.rollout(m, i), f"rollout (method={m} epoch={i})")
                                        for i in range(1, epochs + 1)])
        s = rollouts.summary()
        training[m] = {"labels": s["labels"], "steps": s["rows"], "expert_share": s["expert_share"],
                       "collisions": s["collisions"], "departures": s["departures"], "takeovers": s["takeovers"],
                       "metres": s["metres"]}
    results["training"] = training

    figures = {
        "curves": save(learning_curves_figure(curves), "learning_curves.png"),
        "trajectories": save(trajectories_figure(
            {m: read_drives(layout.evaluation(m) / "drives.npz", world, f"evaluate (method={m})") for m in methods}),
            "trajectories.png"),
    }
    if has_risk:
        safety = read_json(layout.risk_dir / "safety.json", "risk")
        safety = {g: nulls_to_nan(safety[g]) for g in ("inside", "outside")}
        # JSON cannot hold inf (outside > 0 = inside): recompute the ratios from the groups
        safety["ratios"] = {k: ratio(safety["outside"][k], safety["inside"][k]) for k in SAFETY_KEYS[1:]}
        sweep = read_json(layout.risk_dir / "classification.json", "risk")
        tau = sweep["tau"]
        learned = read_json(layout.threshold(), "threshold", keys=("tau",))
        results["tau"] = learned["tau"]
        results["tau_used"] = tau
        results["safety"] = {g: {k: safety[g][k] for k in SAFETY_KEYS} for g in ("inside", "outside")}
        results["safety"]["ratios"] = safety["ratios"]
        results["classification"] = {k: sweep[k] for k in ("thresholds", *SCORES, "best_threshold")}
        example = read_risk_map(layout.risk_dir / "riskmap.npz", world, "risk")
        figures["risk"] = save(risk_maps_figure([("3τ", example, 3 * tau), ("τ", example, tau), ("τ/3", example, tau / 3)]),
                               "risk_maps.png")
        figures["classification"] = save(classification_figure(sweep, tau), "classification.png")
        figures["safety"] = save(safety_figure(safety, paper["safety"]), "safety.png")
    results["git_commit"] = git_commit()
    resolved = OmegaConf.to_yaml(cfg, resolve=True)
    results["config_sha256"] = hashlib.sha256(resolved.encode()).hexdigest()

    write_text(out / "report.md", render(results, compare, paper, figures, has_risk))
    write_json(out / "results.json", results)
    write_text(out / "config.yaml", resolved)
    for m, data in results["methods"].items():
        for point in data["learning_curve"]:
            for key in ("collision_rate", "departure_rate"):
                ctx.log_series(f"report.{m}.{key}", point[key], step=point["labels"])
    headline = {k: v for k, v in results.items() if k in ("methods", "safety", "tau")}
    headline["methods"] = {m: d["final"] for m, d in results["methods"].items()}
    ctx.tracker.log_metrics(ctx.run_id, flat_metrics(headline, prefix=ctx.metric_prefix))
    for name in figures.values():
        ctx.tracker.log_artifact(ctx.run_id, out / name, "report")
    return {"report": str(out / "report.md"), **{f"{m}.departure_rate": d["final"]["departure_rate"]
                                                   for m, d in results["methods"].items()}}


def render(results: dict, compare: dict, paper: dict, figures: dict[str, str], has_risk: bool) -> str:
    methods = list(results["methods"])
    lines = [
        "# HG-DAgger reproduction report",
        "",
        f"Seeds: training seed {results['seeds']['seed']}, evaluation layouts {results['seeds']['layout_seed']}. "
        f"Config sha256 `{results['config_sha256'][:16]}`, git commit `{results['git_commit'][:12]}`.",
        "Paper figures are from Kelly et al. (ICRA 2019); its Table II was measured on a test vehicle, ours in simulation.",
        "",
        "## Driving performance of the final novices (paper Table II)",
        "",
        "Totals over the first samples of the fixed test layouts; Bhattacharyya distance of the executed steering "
        "angles to the expert's on the same layouts (histogram estimator).",
        "",
        table(["method", "# collisions", "collision rate /m", "# departures", "departure rate /m", "Bhattacharyya",
               "paper: coll. /m", "paper: dep. /m", "paper: Bhattacharyya"],
              [[NAMES[m], *(results["methods"][m]["final"][k] for k in (*FINAL_KEYS, "bhattacharyya")),
                paper["driving"][m]["collision_rate"], paper["driving"][m]["departure_rate"], paper["driving"][m]["bhattacharyya"]]
               for m in methods]),
        "",
    ]
    if "hgdagger_closer_than_dagger_pct" in compare:
        lines += [f"HG-DAgger's steering is {compare['hgdagger_closer_than_dagger_pct']:.1f} % closer to the expert's than "
                  f"DAgger's (paper: {paper['hgdagger_closer_than_dagger_pct']} %).", ""]
    lines += [
        "## Learning curves (paper Figs. 3 and 4)",
        "",
        f"![learning curves]({figures['curves']})",
        "",
        table(["method", "labels", "collision rate /m", "± se", "departure rate /m", "± se"],
              [[NAMES[m], p["labels"], p["collision_rate"], p["collision_rate_se"], p["departure_rate"], p["departure_rate_se"]]
               for m in methods for p in results["methods"][m]["learning_curve"]]),
        "",
        "## Training-time safety (all data-gathering rollouts)",
        "",
        table(["method", "labels", "steps", "expert share", "takeovers", "collisions", "departures", "metres"],
              [[NAMES[m], *(results["training"][m][k] for k in ("labels", "steps", "expert_share", "takeovers",
                                                                "collisions", "departures", "metres"))] for m in methods]),
        "",
        "## Test drives (paper Fig. 6)",
        "",
        f"![trajectories]({figures['trajectories']})",
        "",
    ]
    if has_risk:
        s = results["safety"]
        lines += [
            "## Safety inside and outside the estimated permitted set (paper Table I)",
            "",
            f"Learned τ = {fmt(results['tau'])} (paper: {paper['tau']}, in its own doubt units); τ used here = {fmt(results['tau_used'])}.",
            "",
            table(["initialised in", "n", "collision rate /m", "departure rate /m", "departure duration s",
                   "paper: coll. /m", "paper: dep. /m", "paper: duration s"],
                  [["P̂ (doubt ≤ τ)", *(s["inside"][k] for k in SAFETY_KEYS), *(paper["safety"]["inside"][k] for k in SAFETY_KEYS[1:])],
                   ["P̂' (doubt > τ)", *(s["outside"][k] for k in SAFETY_KEYS), *(paper["safety"]["outside"][k] for k in SAFETY_KEYS[1:])],
                   ["ratio P̂'/P̂", "", *(s["ratios"][k] for k in SAFETY_KEYS[1:]), *(paper["safety"]["ratios"][k] for k in SAFETY_KEYS[1:])]]),
            "",
            f"![safety]({figures['safety']})",
            "",
            "## Risk maps (paper Fig. 7)",
            "",
            "Blue: doubt ≤ threshold (P̂), red: above. Doubt sampled along constant-curvature arcs from the ego pose, "
            "linearly interpolated onto the pixels.",
            "",
            f"![risk maps]({figures['risk']})",
            "",
            "## Free vs occupied space against the doubt threshold (paper Fig. 8)",
            "",
            f"![classification]({figures['classification']})",
            "",
        ]
        c = results["classification"]
        best = c["thresholds"].index(c["best_threshold"]) if c["best_threshold"] in c["thresholds"] else None
        at_tau = min(range(len(c["thresholds"])), key=lambda i: abs(c["thresholds"][i] - results["tau_used"]))
        rows = [["learned τ (nearest grid point)", c["thresholds"][at_tau], *(c[k][at_tau] for k in SCORES)]]
        if best is not None:
            rows.append(["F1-optimal threshold", c["thresholds"][best], *(c[k][best] for k in SCORES)])
        lines += [table(["threshold", "value", *SCORES], rows), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    run_stage("report", run)
