"""Stage `report`: every table and figure over the training seeds, beside the paper's numbers,
with a verdict per claim (python -m pipeline.report).

Writes outputs/report/report.md (opening with a written summary of the verdicts), its PNG
figures, results.json (pipeline.results) and config.yaml; outputs/metrics/report.json is the
headline (final figures per method, mean over seeds) for `dvc metrics show`.
"""

from __future__ import annotations

import hashlib
import io
import math
import subprocess
from typing import Any

from omegaconf import OmegaConf

from hgd.algorithms.methods import display_name
from hgd.evaluation.claims import DECISION_RULE, margins_text, summary_text
from hgd.evaluation.config import paper_results
from hgd.evaluation.plots import (
    classification_figure,
    fallback_figure,
    learning_curves_figure,
    risk_maps_figure,
    safety_figure,
    trajectories_figure,
)
from hgd.evaluation.stats import verdict_word
from pipeline import config as C
from pipeline.atomic import write_bytes, write_json, write_text
from pipeline.common import StageContext, run_stage
from pipeline.config import ROOT
from pipeline.markdown import interval, table
from pipeline.readers import read_json, read_records
from pipeline.report_beyond import fallback_section, robot_section
from pipeline.report_study import study_section
from pipeline.results import gather
from pipeline.riskmaps import read_risk_map
from pipeline.stages import made_by

FINAL_COLUMNS = (("collisions", "# collisions"), ("collision_rate", "collisions /m"), ("departures", "# departures"),
                 ("departure_rate", "departures /m"), ("stalls", "# stalls"), ("metres", "metres"),
                 ("progress", "progress"), ("bhattacharyya", "Bhattacharyya (human)"),
                 ("bhattacharyya_ideal", "Bhattacharyya (ideal)"))
TRAINING_COLUMNS = (("labels", "labels"), ("rows", "steps"), ("expert_share", "expert share"), ("takeovers", "takeovers"),
                    ("mean_intervention_s", "mean intervention s"), ("context_switches_per_km", "switches /km"),
                    ("collisions", "collisions"), ("departures", "departures"), ("metres", "metres"))
SAFETY_ROWS = (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"),
               ("departure_duration_s", "departure duration s"))
REFERENCE = {"human": "simulated human", "ideal": "ideal expert"}
TRAJECTORY_LAYOUTS = 2  # Figure 2 draws the first two test layouts: five methods make ten panels
HEADLINE = ("collision_rate", "departure_rate", "stall_rate", "progress", "bhattacharyya")


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    out = layout.report_dir
    results = gather(cfg, layout)
    resolved = OmegaConf.to_yaml(cfg, resolve=True)
    results["git_commit"] = git_commit()
    results["config_sha256"] = hashlib.sha256(resolved.encode()).hexdigest()
    results["layout_seed"] = cfg.eval.layout_seed

    def save(fig, name: str) -> str:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
        write_bytes(out / name, buffer.getvalue())
        return name

    curves = {m: [{**p, **{f"{k}_se": p.get(f"{k}_ci95", 0.0) for k in ("collision_rate", "departure_rate")}}
                                for p in d["learning_curve"]] for m, d in results["methods"].items()}
    figures = {"curves": save(learning_curves_figure(curves), "learning_curves.png")}
    first = layout.for_seed(results["seeds"][0])  # per-seed figures show the first training seed
    world = C.world(cfg)
    figures["trajectories"] = save(trajectories_figure(
        {m: read_records(first.evaluation(m) / "drives.npz", made_by("evaluation", m))
         for m in results["methods"]}, world, expert=read_records(first.expert_drives, made_by("compare")),
        expert_name=REFERENCE["human"], layouts=TRAJECTORY_LAYOUTS), "trajectories.png")
    if "safety" in results:
        means = {g: {k: math.nan if v["mean"] is None else v["mean"] for k, v in results["safety"][g].items()}
                 for g in ("inside", "outside")}
        figures["safety"] = save(safety_figure(means, paper_results()["safety"]), "safety.png")
    if (first.risk_dir / "riskmap.npz").exists():
        sweep = read_json(first.risk_dir / "classification.json", made_by("risk"), types={"tau": float})
        tau = sweep["tau"]
        example = read_risk_map(first.risk_dir / "riskmap.npz", world, made_by("risk"))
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


def render(results: dict, paper: dict, figures: dict[str, str], cfg, *, main_job: bool = True) -> str:
    """report.md; `main_job`: the DVC main job's report, which also says why its condition is the one
    chosen and draws the condition study's tables (a sweep job's or a study condition's does not)."""
    methods = list(results["methods"])
    seeds = results["seeds"]
    lines = [
        "# HG-DAgger reproduction report",
        "",
        summary_text(results["claims"], (results.get("equivalence") or {}).get("margins"))
        if all("statement" in c for c in results["claims"].values())
        else "**No verdicts:** " + "; ".join(f"{k}: {c['sentence']}" for k, c in results["claims"].items()),
        "",
        f"Training seeds {', '.join(map(str, seeds))} (each reruns the whole protocol: expert data, training, "
        f"evaluation); evaluation layouts and starts from eval.layout_seed {results['layout_seed']}, the same for every "
        f"method and seed. Every figure is the mean over seeds with its 95 % Student-t interval in brackets "
        f"(clipped at 0 for non-negative quantities; n/a with one seed). Config sha256 `{results['config_sha256'][:16]}`, "
        f"git commit `{results['git_commit'][:12]}`. Paper figures are from Kelly et al. (ICRA 2019); its Table II "
        "was measured on a test vehicle, ours in simulation.",
        "",
        "**Assumptions.** The paper does not give the distribution of its test initialisations; with "
        f"`eval.starts: {cfg.eval.get('starts', 'nominal')}` the learning-curve and test drives start from states drawn "
        "from its conservative set S (|y| within the road, |θ| ≤ 15°, speed 4–5 m/s, an obstacle within 8 m ahead), "
        "fixed per layout, keeping only starts from which the scripted expert drives "
        f"{cfg.eval.get('start_check_s', 0)} s without a collision, departure or stall (S also holds states a car "
        "length behind a stationary car at 4–5 m/s, from which no driver avoids a crash; a drive from there measures "
        "the start, not the policy); the experts' own drives from these starts are the reference rows of the driving "
        "table. Rates are per metre driven and always shown beside the metres "
        "and the fraction of the road completed, so a policy that stops or leaves the road early cannot score a "
        "perfect rate; a stall (speed below eval.stall_speed for eval.stall_time_s) counts like a collision.",
        "",
        "## The claims",
        "",
    ]
    for k, c in results["claims"].items():
        lines += [f"- **{k}** — {c.get('statement', '')} **{_verdict(c)}.** {c.get('sentence', '')}"]
    dagger_progress = ((results["methods"].get("dagger") or {}).get("final", {}).get("progress") or {}).get("mean")
    if isinstance(dagger_progress, (int, float)) and dagger_progress < 0.5:
        lines += ["", f"*Caveat:* DAgger's final novices complete {dagger_progress:.0%} of the road here on average, "
                  "so R1's and R4's comparisons with DAgger set HG-DAgger against a novice that rarely finishes; "
                  "what the condition study found of DAgger's instability is its R5 finding (below and "
                  "`outputs/study/study.md`)."]
    lines += ["", DECISION_RULE + " " + margins_text((results.get("equivalence") or {}).get("margins")), ""]
    if main_job:
        lines += ["## Where the claims hold, and why this condition", "",
              "The verdicts above are for one condition. `python -m pipeline.study` reruns the protocol (the paper's "
              "three methods, seeds 1–3) under a half-factorial design over the assumptions we had to make — evaluation starts, the "
              "expert's imperfections, training starts, obstacle spacing, the permitted set's heading limit — and "
              "tabulates the same verdicts per condition in `outputs/study/study.md`. This report's condition is chosen "
              "by a rule, not by which condition favours HG-DAgger: the paper's stated parameters (obstacles every "
              "30 ± 5 m, β₁ = 0.85 decaying by 0.85, |D_BC| = 10,000, 5 epochs of 2,000 labels); where the paper is "
              "silent, the assumption closest to its description — a human expert (the `human` preset: reaction "
              "delay, steering noise, wheel lag, over-correction under shared control), test initialisations drawn "
              "at random from its set S, training rollouts from the env's default lane-centre start (its procedure "
              "names no other), and a permitted set that contains the expert's own driving (heading limit "
              f"{cfg.expert.gate.max_heading} rad: the expert's lane changes reach 0.364 rad).", "", *study_section()]
    lines += ["## Driving performance of the final novices (paper Table II)", "",
              "Totals over the first samples of the fixed test layouts, per seed; Bhattacharyya distance of the executed "
              "steering angles to the simulated human's own steering on the same starts and layouts (and to the ideal "
              "expert's).", ""]
    lines += [table(["method", *(label for _, label in FINAL_COLUMNS)],
                    [[display_name(m), *(interval(results["methods"][m]["final"].get(k)) for k, _ in FINAL_COLUMNS)]
                     for m in methods]
                    + [[f"{REFERENCE[r]} (reference)", *(interval(row.get(k)) if k in row else "–" for k, _ in FINAL_COLUMNS)]
                       for r, row in results.get("reference", {}).items()]), ""]
    lines += [table(["paper (vehicle)", "collisions /m", "departures /m", "Bhattacharyya"],
                    [[display_name(m), paper["driving"][m]["collision_rate"], paper["driving"][m]["departure_rate"],
                      paper["driving"][m]["bhattacharyya"]] for m in methods if m in paper["driving"]]), ""]
    lines += ["## Learning curves (paper Figs. 3 and 4)", "",
              f"![Learning curves: mean over {len(seeds)} seeds, bars the 95 % interval]({figures['curves']})", "",
              f"*Figure 1. Collisions and road departures per metre of each method's novices N_1..N_{{K+1}} against "
              f"the labels they were trained on; mean over {len(seeds)} training seeds, bars the 95 % interval; each "
              "method's points are shifted a little along the label axis so that none hides another.*", ""]
    lines += [table(["method", "labels", "collisions /m", "± 95 %", "departures /m", "± 95 %", "metres", "progress"],
                    [[display_name(m), p["labels"], p.get("collision_rate"), p.get("collision_rate_ci95"),
                      p.get("departure_rate"), p.get("departure_rate_ci95"), _int(p.get("metres")), p.get("progress")]
                     for m in methods for p in results["methods"][m]["learning_curve"]]), ""]
    lines += ["## Test drives (paper Fig. 6)", "",
              f"![Test drives of seed {seeds[0]}]({figures['trajectories']})", "",
              f"*Figure 2. The final novices' test drives of training seed {seeds[0]} on the first "
              f"{TRAJECTORY_LAYOUTS} test layouts (Table II drives every layout): for each layout one panel "
              f"per method, its path in colour over the {REFERENCE['human']}'s path from the same start in grey "
              "(x: collision, o: start of a road departure).*", ""]
    lines += ["## Training-time safety and the expert's burden (all data-gathering rollouts, epochs 1..K)", "",
              "Expert share: the fraction of steps the expert drove; switches /km: changes of who drives per km "
              "driven (the burden ThriftyDAgger and later work report).", "",
              table(["method", *(label for _, label in TRAINING_COLUMNS)],
                    [[display_name(m), *(interval(results["methods"][m]["training"].get(k)) for k, _ in TRAINING_COLUMNS)]
                     for m in methods]), ""]
    if "safety" in results:
        s = results["safety"]
        lines += ["## Safety inside and outside the estimated permitted set (paper Table I)", "",
                  f"Learned τ = {interval(results['tau'])} over seeds (paper: {paper['tau']}, in its own doubt units).", "",
                  table(["quantity", "from P̂ (doubt ≤ τ)", "from P̂′ (doubt > τ)", "ratio P̂′/P̂",
                         "paper: P̂", "paper: P̂′"],
                        [[label, interval(s["inside"][k]), interval(s["outside"][k]), interval(s["ratios"][k]),
                          paper["safety"]["inside"][k], paper["safety"]["outside"][k]] for k, label in SAFETY_ROWS]), "",
                  "A ratio is undefined for a seed whose P̂ value is 0 (or whose group drove no metre): such seeds are "
                  "counted in the ratio's `n_inf` field of results.json and left out of its interval; `pooled` is the "
                  "ratio of the means.", ""]
        if "safety" in figures:
            lines += [f"![Safety inside and outside P̂]({figures['safety']})", "",
                      "*Figure 3. Table I as bars: means over seeds (ours) beside the paper's (hatched).*", ""]
        if "risk" in figures:
            lines += ["## Risk maps (paper Fig. 7)", "", f"![Risk maps]({figures['risk']})", "",
                      f"*Figure 4. Training seed {seeds[0]}'s final HG-DAgger novice around one ego pose, at three "
                      "thresholds: each pixel is in P̂ (doubt ≤ the threshold) or P̂′ (above), or unreached by the "
                      "sampled arcs; the legend names the colours, the ego car and the obstacles.*", "",
                      f"![Classification against threshold]({figures['classification']})", "",
                      f"*Figure 5. Free vs occupied pixels classified by doubt against the threshold (seed {seeds[0]}); "
                      "dashed: the learned τ; stars: each score's optimum (hollow on the grid's edge).*", ""]
        lines += ["## τ against the classification optimum (paper Fig. 8)", "",
                  table(["seed", "τ", "balanced-accuracy optimum", "τ / optimum", "optimum on the grid's edge"],
                        [[str(seed), r["tau"], r["classification"]["best_threshold_balanced_accuracy"],
                          _ratio(r["tau"], r["classification"]["best_threshold_balanced_accuracy"]),
                          "yes" if r["classification"]["on_edge"] else "no"]
                         for seed, r in zip(seeds, results["risk"])]), ""]
    hold = ", the human gate's own minimum hold" if cfg.eval.fallback_hold_s == cfg.expert.gate.min_hold else ""
    lines += robot_section(results, cfg) + fallback_section(results, figures.get("fallback"), hold)
    return "\n".join(lines)


def _int(v: Any) -> Any:
    return int(round(v)) if isinstance(v, float) and math.isfinite(v) else v


def _verdict(claim: dict) -> str:
    return verdict_word(claim).capitalize()


def _ratio(a: Any, b: Any) -> float | None:
    return a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b else None


if __name__ == "__main__":
    run_stage("report", run)
