"""report.md, section by section: the first screen (pipeline.reporting.summary), the claims, why
this condition, Table II, the learning curves, the test drives, the expert's burden, Table I with the
risk maps, and the sections beyond the paper (pipeline.reporting.beyond)."""

from __future__ import annotations

import math
from typing import Any

from hgd.algorithms.gates import CAUSES
from hgd.algorithms.methods import DAGGER, display_name
from hgd.evaluation.claims import DECISION_RULE, margins_text
from hgd.evaluation.stats import verdict_word
from pipeline.reporting.markdown import interval, intervals, table
from pipeline.reporting.beyond import fallback_section, robot_section
from pipeline.reporting.study import condition, study_section
from pipeline.reporting.summary import first_screen

FINAL_COLUMNS = (("collisions", "# collisions"), ("collision_rate", "collisions /m"), ("departures", "# departures"),
                 ("departure_rate", "departures /m"), ("stalls", "# stalls"), ("metres", "metres"),
                 ("progress", "progress"), ("lane_line_share", "lane-line share"), ("bhattacharyya", "Bhattacharyya (human)"),
                 ("bhattacharyya_ideal", "Bhattacharyya (ideal)"))
TRAINING_COLUMNS = (("labels", "labels"), ("rows", "steps"), ("expert_share", "expert share"), ("takeovers", "takeovers"),
                    ("mean_intervention_s", "mean intervention s"), ("context_switches_per_km", "switches /km"),
                    ("collisions", "collisions"), ("departures", "departures"), ("metres", "metres"))
SAFETY_ROWS = (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"),
               ("departure_duration_s", "departure duration s"))
REFERENCE = {"human": "simulated human", "ideal": "ideal expert"}
TRAJECTORY_LAYOUTS = 2  # Figure 2 draws the first two test layouts: five methods make ten panels

def render(results: dict, paper: dict, figures: dict[str, str], cfg, *, main_job: bool = True) -> str:
    """report.md: its first screen (the claims' table, the best method on what, the learning curves),
    then each section; `main_job`: the DVC main job's report, which also says why its condition is
    the one chosen and draws the condition study's tables (a sweep job's or a study condition's does not)."""
    hold = ", the human gate's own minimum hold" if cfg.eval.fallback.hold_s == cfg.expert.gate.min_hold else ""
    sections = [_opening(results, paper, figures, cfg, main_job), _claims(results), _why_this_condition(cfg, results) if main_job else [],
                _driving(results, paper, cfg), _curves(results), _drives(results, figures), _training(results),
                _safety(results, paper, figures) if "safety" in results else [],
                robot_section(results, cfg), fallback_section(results, figures.get("fallback"), hold)]
    return "\n".join(line for section in sections for line in section)


def _opening(results: dict, paper: dict, figures: dict[str, str], cfg: Any, main_job: bool) -> list[str]:
    seeds = results["seeds"]
    return [
        "# HG-DAgger reproduction report",
        "",
        *first_screen(results, paper, figures.get("curves"), condition("main-ideal", main=results) if main_job else None),
        f"*Figure 1. Collisions and road departures per metre of each method's novices N_1..N_{{K+1}} against "
        f"the labels they were trained on; mean over {len(seeds)} training seeds, bars the 95 % interval; each "
        "method's points are shifted a little along the label axis so that none hides another.*",
        "",
        f"Training seeds {', '.join(map(str, seeds))} (each reruns the whole protocol: expert data, training, "
        f"evaluation); evaluation layouts and starts from eval.layout_seed {results['layout_seed']}, the same for every "
        f"method and seed. Every figure is the mean over seeds with its 95 % Student-t interval over the seeds in "
        f"brackets, the test starts held fixed (clipped at 0 for non-negative quantities; n/a with one seed); in the "
        f"final novices' table the braces beside it hold the 95 % two-level bootstrap over the seeds and, within each, "
        f"over its test starts, which adds the error of having drawn the starts from S. Config sha256 `{results['config_sha256'][:16]}`, "
        f"git commit `{results['git_commit'][:12]}`. Paper figures are from Kelly et al. (ICRA 2019); its Table II "
        "was measured on a test vehicle, ours in simulation.",
        "",
        "**Assumptions.** The paper does not give the distribution of its test initialisations; with "
        f"`eval.starts: {cfg.eval.get('starts', 'nominal')}` the learning-curve and test drives start from states drawn "
        f"from its conservative set S ({_start_set(results)}), "
        "fixed per layout, keeping only starts from which the scripted expert drives "
        f"{cfg.eval.get('start_set', {}).get('check_s', 0)} s without a collision, departure or stall (S also holds states a car "
        "length behind a stationary car at 4–5 m/s, from which no driver avoids a crash; a drive from there measures "
        "the start, not the policy); the experts' own drives from these starts are the references of the Bhattacharyya "
        "distances, and their drives of the paper's layouts the reference rows of its table. Rates are per metre driven and always shown beside the metres "
        "and the fraction of the road completed, so a policy that stops or leaves the road early cannot score a "
        "perfect rate; a stall (speed below eval.start_set.stall_speed for eval.start_set.stall_time_s) counts like a "
        "collision.",
        "",
        *_permitted(results),
    ]


def _start_set(results: dict) -> str:
    """S's numbers as used (results.json's world.start_set)."""
    s = (results.get("world") or {}).get("start_set")
    if not s:
        return "|y| within the road, |θ| ≤ 15°, speed 4–5 m/s, an obstacle within 8 m ahead"
    return (f"|y| ≤ {s['y_range']:g} m, from {s['y_range_from']}; |θ| ≤ {s['heading_deg']:g}°; speed "
            f"{s['speed'][0]:g}–{s['speed'][1]:g} m/s; an obstacle within {s['obstacle_distance']:g} m ahead")


def _permitted(results: dict) -> list[str]:
    """The permitted set P the simulated person judges by, fitted to the expert (results.json's world)."""
    w = results.get("world") or {}
    p, outside = w.get("permitted"), w.get("expert_outside_p")
    if not p or not outside:
        return []
    def limits(key: str, unit: str) -> str:
        values = sorted({v for v in p[key]["per_seed"] if v is not None})
        span = f"{values[0]:g}" if len(values) == 1 else f"{values[0]:g}–{values[-1]:g}"
        return f"{key} {span} {unit}"
    fitted = ", ".join(p["fitted"]) or "none (all set in the config)"
    return [f"**The permitted set P** (the simulated person's judgement of safety, HG-DAgger's gate): "
            f"{limits('max_heading', 'rad')}, {limits('edge_margin', 'm')}, {limits('lateral_margin', 'm')}, "
            f"{limits('ttc', 's')} over the seeds (fitted: {fitted}; the expert's own |θ| reaches "
            f"{max(v for v in p['max_abs_heading']['per_seed'] if v is not None):.3f} rad). {p['rule']}. The expert's own "
            f"D_BC steps outside P: {outside['mean']:.3%} on average (per seed: "
            f"{', '.join(f'{v:.2%}' for v in outside['per_seed'])}; world.expert_outside_p in results.json).", ""]


def _claims(results: dict) -> list[str]:
    """Each claim's wording, verdict and figures, once; the decision rule, once."""
    if not all("statement" in c for c in results["claims"].values()):
        return []  # no verdicts without the paper's three methods: the first screen says why
    lines = ["## The claims", ""]
    for k, c in results["claims"].items():
        lines += [f"- **{k}** — {c.get('statement', '')} **{_verdict(c)}.** {c.get('sentence', '')}"]
    dagger_progress = ((results["methods"].get(DAGGER) or {}).get("final", {}).get("progress") or {}).get("mean")
    if isinstance(dagger_progress, (int, float)) and dagger_progress < 0.5:
        lines += ["", f"*Caveat:* DAgger's final novices complete {dagger_progress:.0%} of the road here on average, "
                  "so R1's and R4's comparisons with DAgger set HG-DAgger against a novice that rarely finishes; "
                  "what the condition study found of DAgger's instability is its R5 finding (below and "
                  "`outputs/study/study.md`)."]
    return lines + ["", DECISION_RULE + " " + margins_text((results.get("equivalence") or {}).get("relative")), ""]


def _why_this_condition(cfg: Any, results: dict) -> list[str]:
    return ["## Where the claims hold, and why this condition", "",
              "The verdicts above are for one condition. `python -m pipeline.study` reruns the protocol under a "
              "factorial design over the assumptions we had to make and tabulates the same verdicts per condition in "
              "`outputs/study/study.md` (what the committed study ran, below, is read from its own file). This "
              "report's condition is chosen "
              "by a rule, not by which condition favours HG-DAgger: the paper's stated parameters (obstacles every "
              f"{_g(cfg.env.obstacle_spacing)} ± {_g(cfg.env.obstacle_jitter)} m, {_beta(cfg)}, |D_BC| = "
              f"{cfg.protocol.seed_labels:,}, {cfg.protocol.epochs} epochs of {cfg.protocol.labels_per_epoch:,} labels); "
              "where the paper is "
              "silent, the assumption closest to its description — a human expert (the `human` preset: reaction "
              "delay, steering noise, wheel lag, over-correction under shared control), test initialisations drawn "
              "at random from its set S, training rollouts from the env's default lane-centre start (its procedure "
              "names no other), and a permitted set fitted to the expert's own driving (above: its rule, and its limits "
              "in this condition).", "", *study_section(main=results)]


def _g(x: Any) -> str:
    return f"{float(x):g}"


def _beta(cfg: Any) -> str:
    """DAgger's beta schedule as configured (methods.dagger.schedule), in words."""
    s = ((cfg.get("methods") or {}).get(DAGGER) or {}).get("schedule") or {}
    if s.get("kind") == "exponential":
        return f"β₁ = {_g(s['initial'])} decaying by {_g(s['decay'])}"
    return f"DAgger's β schedule {dict(s)}" if s else "DAgger's β schedule"


def _driving(results: dict, paper: dict, cfg: Any) -> list[str]:
    """Table II: the final novices on the test starts, then the paper's own drive beside the paper's numbers."""
    methods, ev = list(results["methods"]), cfg.eval
    starts = next((d["final"]["collision_rate"].get("starts") for d in results["methods"].values()
                   if (d["final"].get("collision_rate") or {}).get("starts") is not None), None)
    lines = ["## Driving performance of the final novices (paper Table II)", "",
              f"Each seed's final novice from {starts} test starts (eval.final.starts), each on its own fixed layout "
              f"and drawn from S, each drive capped at eval.drive_s = {ev.drive_s:g} s; totals and rates over all of "
              "its drives. The verdicts rest on these drives. [brackets]: 95 % Student-t over training seeds, the "
              "starts held fixed; {braces}: 95 % two-level bootstrap over the seeds and, within each, over its starts. "
              "Bhattacharyya: the distance of the executed steering angles, pooled over these starts, to the "
              "simulated human's (and the ideal expert's) own steering from the same starts and layouts. Lane-line share: the share of the drives' "
              "time straddling the lane line with no car beside (a measure the paper, on 3 m lanes, did not need: "
              "where the cars of the two lanes leave a gap wider than the car, driving along the line hits nothing).", ""]
    lines += [table(["method", *(label for _, label in FINAL_COLUMNS)],
                    [[display_name(m), *(intervals(results["methods"][m]["final"].get(k)) for k, _ in FINAL_COLUMNS)]
                     for m in methods]), ""]
    lines += [f"The paper's drive, as its own row: totals over the first {ev.final.samples:,} samples of "
              f"{ev.final.layouts} fixed test layouts per seed (eval.final.samples, eval.final.layouts), the drive the "
              "paper's Table II reports, and the drive its Bhattacharyya metric is on; here the distance of the executed "
              "steering angles to the simulated human's own steering on the same layouts (and to the ideal "
              f"expert's). [brackets]: 95 % Student-t over training seeds, the {ev.final.layouts} layouts held fixed. "
              "The verdicts rest on the test starts above, not on this drive.", ""]
    paper_rows = [[display_name(m), *(interval((results["methods"][m].get("paper_drive") or {}).get(k))
                                      for k, _ in FINAL_COLUMNS)] for m in methods]
    lines += [table(["method", *(label for _, label in FINAL_COLUMNS)], paper_rows
                    + [[f"{REFERENCE[r]} (reference)", *(interval(row.get(k)) if k in row else "–" for k, _ in FINAL_COLUMNS)]
                       for r, row in results.get("reference", {}).items()]), ""]
    lines += [table(["paper (vehicle)", "collisions /m", "departures /m", "Bhattacharyya"],
                    [[display_name(m), paper["driving"][m]["collision_rate"], paper["driving"][m]["departure_rate"],
                      paper["driving"][m]["bhattacharyya"]] for m in methods if m in paper["driving"]]), ""]
    return lines


def _curves(results: dict) -> list[str]:
    methods = list(results["methods"])
    return ["## Learning curves (paper Figs. 3 and 4)", "",
            "Figure 1 (at the top) draws these points: mean over seeds and the 95 % interval's half-width.", "",
            table(["method", "labels", "collisions /m", "± 95 %", "departures /m", "± 95 %", "metres", "progress"],
                    [[display_name(m), p["labels"], p.get("collision_rate"), p.get("collision_rate_ci95"),
                      p.get("departure_rate"), p.get("departure_rate_ci95"), _int(p.get("metres")), p.get("progress")]
                     for m in methods for p in results["methods"][m]["learning_curve"]]), ""]


def _drives(results: dict, figures: dict[str, str]) -> list[str]:
    seeds = results["seeds"]
    return ["## Test drives (paper Fig. 6)", "",
              f"![Test drives of seed {seeds[0]}]({figures['trajectories']})", "",
              f"*Figure 2. The final novices' test drives of training seed {seeds[0]} on the first "
              f"{TRAJECTORY_LAYOUTS} test layouts (Table II drives every layout): for each layout one panel "
              f"per method, its path in colour over the {REFERENCE['human']}'s path from the same start in grey "
              "(x: collision, o: start of a road departure).*", ""]


def _training(results: dict) -> list[str]:
    methods = list(results["methods"])
    rows = [[display_name(m), *(interval(results["methods"][m]["training"].get(k)) for k, _ in TRAINING_COLUMNS)]
            for m in methods]
    rows += [[f"{display_name(m)}: its critic's novice-only drives",
              *(interval(d["training"]["critic_drives"].get(k)) for k, _ in TRAINING_COLUMNS)]
             for m, d in results["methods"].items() if "critic_drives" in d["training"]]
    return ["## Training-time safety and the expert's burden (all data-gathering rollouts, epochs 1..K)", "",
              "Expert share: the fraction of steps the expert drove; switches /km: changes of who drives per km "
              "driven (the burden ThriftyDAgger and later work report). A method whose gate reads a risk critic "
              "(ThriftyDAgger) also drives the novice alone to train it, every epoch: those drives gather no label "
              "but crash as any other, and have their own row.", "",
              table(["method", *(label for _, label in TRAINING_COLUMNS)], rows), "", *_takeover_causes(results)]


def _takeover_causes(results: dict) -> list[str]:
    """Who made the expert take control, per method and cause, and the labels' error against the ideal expert."""
    causes = [c for c in CAUSES if any(c in d["training"].get("takeovers_by_cause", {}) for d in results["methods"].values())]
    rows = [[display_name(m), interval(d["training"].get("label_error_rad")),
             *(interval(d["training"].get("takeovers_by_cause", {}).get(c)) if c in d["training"].get("takeovers_by_cause", {})
               else "–" for c in causes)] for m, d in results["methods"].items()]
    return ["Takeovers by cause (over epochs 1..K: *person* the simulated person's own judgement, HG-DAgger's gate; "
            "*coin* DAgger's coin giving the expert a step the novice had; *novelty* and *risk* ThriftyDAgger's tests; "
            "*doubt* and *discrepancy* EnsembleDAgger's, a takeover counted under each test that failed) and the "
            "label error: mean |steering label − the ideal expert's steering at the same state| over the labelled "
            "steps (rad). One person model labels under every gate; their commands are over-corrected only where "
            "they label without driving (DAgger).", "",
            table(["method", "label error rad", *(f"takeovers: {c}" for c in causes)], rows), ""]


def _safety(results: dict, paper: dict, figures: dict[str, str]) -> list[str]:
    """Table I, the risk maps and Fig. 8's comparison of tau with the classification optimum."""
    seeds, s = results["seeds"], results["safety"]
    lines = ["## Safety inside and outside the estimated permitted set (paper Table I)", "",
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
    return lines


def _int(v: Any) -> Any:
    return int(round(v)) if isinstance(v, float) and math.isfinite(v) else v


def _verdict(claim: dict) -> str:
    return verdict_word(claim).capitalize()


def _ratio(a: Any, b: Any) -> float | None:
    return a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b else None
