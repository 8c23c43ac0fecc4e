"""The report's data: every seed's evaluation artifacts gathered into results.json.

results.json (the contract outside checks rely on):
  seeds                               the training seeds, in order
  methods.<m>.final.<metric>          {"mean", "ci": [lo, hi] | null, "per_seed": [...], "n", "starts",
                                      "ci_starts"}: the final novice from eval.final.starts test starts per
                                      seed (hgd.evaluation.episodes.start_episodes; the Bhattacharyya
                                      distances too, against the references' drives from the same starts);
                                      starts: test starts per seed; ci_starts (counts, metres, rates,
                                      progress, the distances): the two-level bootstrap
  methods.<m>.paper_drive.<metric>    the same keys for the paper's drive (final_episodes: eval.final.layouts
                                      layouts, totals over the first eval.final.samples samples), the
                                      row to set beside the paper's Table II
  methods.<m>.learning_curves         per seed, the learning curve N_1..N_{K+1}
  methods.<m>.learning_curve          mean over seeds, epoch by epoch, with 95 % half-widths
  methods.<m>.training.<metric>       data-gathering rollouts: labels, expert share, takeovers, ...;
                                      label_error_rad: mean |steering label - the ideal expert's| over the
                                      labelled steps; takeovers_by_cause.<cause>: takeovers each cause made
                                      (hgd.algorithms.gates.CAUSES, those of the method's gate), each a summary;
                                      critic_drives.<metric>: a critic's own novice-only drives (ThriftyDAgger)
                                      threshold_refits: the gate's threshold refits per epoch (ThriftyDAgger)
  methods.<m>.fallback                the final novice under the test-time fallback (stage fallback):
                                      tau_multiple, hold_s, <brake|expert>.at_multiple.<metric> and
                                      .curve (per tau multiple), over seeds
  reference.<human|ideal>.<metric>    the simulated human's and the ideal expert's own test drives
  risk                                per seed: tau, safety inside/outside P-hat, classification optimum
  safety.<inside|outside|ratios>.<k>  over seeds, as final
  claims.<R1|R2|R3|R4|final>          verdict (holds/fails/undecided, by hgd.evaluation.verdicts.CLAIM_RULE), holds
                                      (true/false/null), measurable, seeds_needed and decision_likely (undecided
                                      only; 80 % power; null: unknown, or beyond the cap with seeds_needed_more_than),
                                      statement, numbers (each paired comparison with side, strict, its measured
                                      verdict, outcome, measurable, no_event_share, diff, ci90, margin, margin_rule,
                                      p_improvement {mean, ci}), sentence; R3 also signed_log2 {mean, ci, per_seed},
                                      direction (below / above / either) and share_below/above/within_factor_2
  world.expert_outside_p              {"mean", "ci", "per_seed", "n"}: the share of the expert's D_BC steps outside
                                      the permitted set P fitted to it (stage permitted), per training seed
  world.permitted                     P's limits per seed (max_heading, edge_margin, lateral_margin, ttc, each as
                                      over seeds), the expert's heading envelope, the limits fitted and the rule
  world.start_set                     the numbers of S the starts were drawn from: y_range (m, and where it
                                      came from), heading_deg, speed [min, max], obstacle_distance (m)
  equivalence                         {rule, relative, parts}: the margin rule, the relative margins (eval.margins)
                                      and per claim and comparison the δ it used (relative, reference group, its mean)
  intervals                           {ci, ci_starts, bootstrap}: what each interval covers, in words
Intervals: hgd.evaluation.stats -- ci: 95 % Student-t over training seeds with the test starts held
fixed (clipped at 0 for non-negative quantities, null with fewer than two seeds); ci_starts: the
95 % two-level percentile bootstrap over the seeds and, within each, over its starts
(stats.nested_bootstrap), which adds the error of drawing the starts from S.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np

from omegaconf import DictConfig

from hgd.algorithms.methods import ALL_METHODS, PAPER_METHODS
from hgd.errors import DataError
from hgd.evaluation.claims import CLAIMS, claims, margins_used
from hgd.evaluation.config import equivalence_margins
from hgd.evaluation.bhattacharyya import distance_from_counts
from hgd.evaluation.stats import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    nested_bootstrap,
    ratio_summary,
    seed_summary,
    two_level_bootstrap,
)
from hgd.evaluation.starts import y_range
from hgd.evaluation.margins import MARGIN_RULE
from hgd.experts.gate import UNFITTED
from hgd.experts.permitted import RULE as PERMITTED_RULE
from pipeline.base import config as C
from pipeline.base.layout import Layout
from pipeline.base.json_readers import (
    BY_CAUSE,
    CRITIC_DRIVES,
    REFERENCES,
    read_compare,
    read_curve,
    read_fallback,
    read_final,
    read_steering,
    read_training,
)
from pipeline.base.readers import MissingArtifact, read_json, read_permitted
from pipeline.stages import made_by

SAFETY_KEYS = ("collision_rate", "departure_rate", "departure_duration_s")
SIGNED = ("bhattacharyya_diff",)  # quantities that may be negative (none of the final metrics today)
FRACTIONS = ("progress", "expert_share", "fallback_share", "lane_line_share", "expert_outside_p",
             "fits_stopped_early")  # shares: intervals clipped at 1 as well as 0
# a final metric's per-seed value from its per-start values (driving.per_start): (numerator,
# denominator or None for a sum, the denominator's floor: summarise's stall_rate floors metres at 1 m)
FROM_STARTS = {"collisions": ("collisions", None, 0.0), "departures": ("departures", None, 0.0),
               "stalls": ("stalls", None, 0.0), "metres": ("metres", None, 0.0), "samples": ("samples", None, 0.0),
               "collision_rate": ("collisions", "metres", 0.0), "departure_rate": ("departures", "metres", 0.0),
               "stall_rate": ("stalls", "metres", 1.0), "progress": ("covered", "nominal", 0.0),
               "lane_line_share": ("lane_line", "samples", 0.0)}
BHATTACHARYYA = tuple(REFERENCES)  # compare.json's distances, on the test starts (paper_*: the paper drive)
INTERVALS = {
    "ci": "95 % Student-t interval of the mean over training seeds, each seed's value on its fixed test "
          "starts (the starts held fixed: it leaves out the error of drawing them)",
    "ci_starts": "95 % two-level percentile bootstrap of the mean over training seeds: the seeds resampled, and "
                 "within each seed drawn its test starts resampled (the seed spread and the start-sampling error)",
    "bootstrap": {"resamples": BOOTSTRAP_RESAMPLES, "seed": BOOTSTRAP_SEED},
}


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _value(v: Any) -> float | None:
    return float(v) if _number(v) and math.isfinite(v) else None


def over_seeds(rows: list[dict], keys: list[str] | None = None) -> dict[str, dict]:
    """{key: seed_summary of row[key] over rows (seeds)} for every numeric key of the rows."""
    keys = keys or sorted({k for r in rows for k, v in r.items() if _number(v) or v is None})
    return {k: seed_summary([_value(r.get(k)) for r in rows], nonnegative=k not in SIGNED, name=k,
                            upper=1.0 if k in FRACTIONS else None) for k in keys}


def _bhattacharyya(compare: dict, method: str) -> dict[str, float | None]:
    """compare.json's distances of `method`: on the test starts ("bhattacharyya": vs the simulated human,
    "bhattacharyya_ideal") and on the paper drive ("paper_bhattacharyya", "paper_bhattacharyya_ideal")."""
    entry = compare.get(method)
    keys = (*BHATTACHARYYA, *(f"paper_{k}" for k in BHATTACHARYYA))
    return {k: _value(entry.get(k)) for k in keys} if isinstance(entry, dict) else dict.fromkeys(keys)


def bhattacharyya_bootstrap(novice: list[list[list[int]]], reference: list[list[list[int]]]) -> list[float] | None:
    """The two-level bootstrap interval of the mean over seeds of the Bhattacharyya distance between the
    novice's and the reference's steering histograms pooled over the resampled starts (the same starts for
    both: the drives are matched start by start); ``novice[s][j]``: seed s's start j's counts."""
    p = [np.asarray(h, dtype=np.float64) for h in novice]
    q = [np.asarray(h, dtype=np.float64) for h in reference]
    if [a.shape for a in p] != [b.shape for b in q]:
        raise DataError("steering_counts: the novice's and the reference's per-start histograms do not match")
    return two_level_bootstrap([a.shape[0] for a in p],
                               lambda s, starts: distance_from_counts(p[s][starts].sum(axis=1), q[s][starts].sum(axis=1)))


def final_summaries(finals: list[dict], references: list[dict] | None = None) -> dict[str, dict]:
    """over_seeds of the final novices' per-seed summaries (final.json with the Bhattacharyya distances on the
    same test starts), each with ``starts`` (test starts per seed: the fewest of any seed) and, where
    per-start values make it, ``ci_starts`` (stats.nested_bootstrap over seeds and starts; the distances:
    bhattacharyya_bootstrap against ``references``, each seed's steering.json)."""
    out = over_seeds([{k: v for k, v in f.items() if not k.startswith("paper_")} for f in finals])
    per = [f.get("per_start") for f in finals]
    counts = [len(p.get("metres", [])) for p in per if isinstance(p, dict)]
    starts = min(counts) if len(counts) == len(finals) else None
    hists = [f.get("steering_counts") for f in finals]
    for key, entry in out.items():
        entry["starts"] = starts
        if key in FROM_STARTS and starts is not None:
            num, den, floor = FROM_STARTS[key]
            entry["ci_starts"] = nested_bootstrap([p[num] for p in per], None if den is None else [p[den] for p in per],
                                                  floor=floor)
        elif key in BHATTACHARYYA and references is not None and all(h is not None for h in hists):
            entry["ci_starts"] = bhattacharyya_bootstrap(hists, [r[REFERENCES[key]] for r in references])
    return out


def paper_summaries(finals: list[dict], paper_starts: int) -> dict[str, dict]:
    """over_seeds of the paper drive's per-seed summaries (final.json's paper_drive, with the Bhattacharyya
    distances on it, compare.json's paper_*), each with ``starts``: eval.final.layouts."""
    rows = [{**f["paper_drive"], **{k: f.get(f"paper_{k}") for k in BHATTACHARYYA if f"paper_{k}" in f}} for f in finals]
    return {k: {**v, "starts": paper_starts} for k, v in over_seeds(rows).items()}


def training_summaries(training: list[dict]) -> dict[str, Any]:
    """over_seeds of the training rollouts' figures (training.json), with takeovers_by_cause summarised
    per cause: {cause: {mean, ci, per_seed}}."""
    flat = [{k: v for k, v in t.items() if k not in (BY_CAUSE, CRITIC_DRIVES)} for t in training]
    out = {**over_seeds(flat), BY_CAUSE: over_seeds([t.get(BY_CAUSE) or {} for t in training])}
    if all(CRITIC_DRIVES in t for t in training):
        out[CRITIC_DRIVES] = over_seeds([t[CRITIC_DRIVES] for t in training])
    return out


def mean_curve(curves: list[list[dict]]) -> list[dict]:
    """Epoch by epoch over seeds: mean labels, and mean and 95 % half-width of each rate."""
    points = []
    for epoch in range(min(len(c) for c in curves)):
        rows = [c[epoch] for c in curves]
        point: dict[str, Any] = {"labels": sum(r["labels"] for r in rows) / len(rows)}
        for key in ("collision_rate", "departure_rate", "stall_rate", "progress", "metres"):
            if any(key in r for r in rows):
                s = seed_summary([_value(r.get(key)) for r in rows], nonnegative=True, name=key)
                point[key] = s["mean"]
                point[f"{key}_ci95"] = (s["ci"][1] - s["ci"][0]) / 2 if s["ci"] else 0.0
        points.append(point)
    return points


def compared_methods(cfg: DictConfig) -> tuple[str, ...]:
    """The methods a run's compare and report read, in registry order: protocol.methods (the DVC
    DAG's) and the run's own method (a sweep job's, `method=...`); a folder left by any other
    method is not read."""
    wanted = {*cfg.protocol.methods, cfg.method.name}
    return tuple(m for m in ALL_METHODS if m in wanted)


def gather(cfg: DictConfig, layout: Layout) -> dict[str, Any]:
    """Read every seed's artifacts; return results.json's content (claims included)."""
    seeds = [int(s) for s in cfg.protocol.seeds]
    views = [layout.for_seed(s) for s in seeds]
    methods = [m for m in compared_methods(cfg) if (views[0].evaluation(m) / "final.json").exists()]
    if not methods:
        raise MissingArtifact(f"no evaluation under {layout.root / 'eval'}: run the evaluate stages first")
    compares = [read_compare(v.compare, partial(made_by, "compare")) for v in views]
    steering = [read_steering(v.reference_steering, partial(made_by, "compare"))
                if v.reference_steering.exists() else None for v in views]
    out: dict[str, Any] = {"seeds": seeds, "methods": {}, "intervals": INTERVALS}
    paper_starts = int(C.evaluation(cfg).final.layouts)
    claim_input: dict[str, Any] = {"seeds": seeds, "methods": {}}
    for m in methods:
        finals, curves, training = [], [], []
        for v, compare in zip(views, compares):
            final = read_final(v.evaluation(m) / "final.json", partial(made_by, "evaluation", m))
            finals.append({**final, **_bhattacharyya(compare, m)})
            curves.append(read_curve(v.evaluation(m) / "curve.json", partial(made_by, "evaluation", m)))
            training.append(read_training(v.evaluation(m) / "training.json", partial(made_by, "evaluation", m)))
        out["methods"][m] = {
            "final": final_summaries(finals, None if None in steering else steering),
            **({"paper_drive": paper_summaries(finals, paper_starts)} if all("paper_drive" in f for f in finals) else {}),
            "learning_curves": curves,
            "learning_curve": mean_curve(curves),
            "training": training_summaries(training),
            **_fallback(views, m),
        }
        claim_input["methods"][m] = {"curve": curves, "final": finals,
                                     "bhattacharyya": [f.get("bhattacharyya") for f in finals]}
    # the experts' own drives from the same starts (the Bhattacharyya references)
    out["reference"] = {name: over_seeds([c[key] for c in compares])
                        for name, key in (("human", "expert"), ("ideal", "ideal")) if all(key in c for c in compares)}
    risk = [_risk(v) for v in views]
    out["risk"] = risk
    if all(r is not None for r in risk):
        out["safety"] = {g: over_seeds([r["safety"][g] for r in risk], list(SAFETY_KEYS)) for g in ("inside", "outside")}
        out["safety"]["ratios"] = {k: ratio_summary([_value(r["safety"]["outside"].get(k)) for r in risk],
                                                    [_value(r["safety"]["inside"].get(k)) for r in risk])
                                   for k in SAFETY_KEYS}
        out["tau"] = seed_summary([_value(r["tau"]) for r in risk], nonnegative=True, name="tau")
    out["world"] = world_summary(cfg, views)
    margins = equivalence_margins(C.evaluation(cfg))
    out["equivalence"] = {"rule": MARGIN_RULE, "relative": margins}
    if set(PAPER_METHODS) <= set(methods) and all(r is not None for r in risk):
        claim_input["risk"] = risk
        out["claims"] = claims(claim_input, margins=margins)
        out["equivalence"]["parts"] = margins_used(out["claims"])
    else:
        why = "a paper method was not evaluated" if not set(PAPER_METHODS) <= set(methods) else "a seed has no risk evaluation"
        out["claims"] = {k: {"verdict": "undecided", "holds": None, "seeds_needed": None,
                             "sentence": f"undecidable: {why}"} for k in CLAIMS}
    return out


def world_summary(cfg: DictConfig, views: list[Layout]) -> dict[str, Any]:
    """results.json's world section (module doc): P fitted to the expert, per seed (the permitted stage's
    files), and the set S the starts came from."""
    fits = [read_permitted(v.permitted(), partial(made_by, "permitted"))[1] for v in views]
    world, ev = C.world(cfg), C.evaluation(cfg)
    permitted = over_seeds([{**{k: f["gate"][k] for k in UNFITTED}, "max_abs_heading": f["max_abs_heading"]}
                            for f in fits])
    return {
        "expert_outside_p": over_seeds(fits, ["expert_outside_p"])["expert_outside_p"],
        "permitted": {**permitted, "fitted": fits[0]["fitted"], "rule": PERMITTED_RULE},
        "start_set": {"y_range": y_range(world, ev),
                      "y_range_from": "the road's width (the car's body on it)" if ev.start_set.y_range is None
                      else "eval.start_set.y_range",
                      "heading_deg": ev.start_set.heading_deg, "speed": [ev.start_set.speed_min, ev.start_set.speed_max],
                      "obstacle_distance": ev.start_set.obstacle_distance},
    }


FALLBACK_KEYS = ("collision_rate", "departure_rate", "stall_rate", "progress", "fallback_share", "switches_per_km",
                 "mean_fallback_s")


def _fallback(views: list[Layout], method: str) -> dict[str, Any]:
    """{"fallback": {tau_multiple, hold_s, <brake|expert>: {at_multiple: over seeds, curve: [per multiple:
    {multiple, <key>: over seeds}]}}} from every seed's fallback.json, or {} where a seed has none."""
    paths = [v.fallback(method) for v in views]
    if not all(p.exists() for p in paths):
        return {}
    runs = [read_fallback(p, partial(made_by, "fallback", method)) for p in paths]
    if any(r.get("tau") is None for r in runs):
        return {}
    out: dict[str, Any] = {"tau_multiple": runs[0]["tau_multiple"], "hold_s": runs[0]["hold_s"]}
    for name in runs[0]["curves"]:
        multiples = [p["multiple"] for p in runs[0]["curves"][name]]
        out[name] = {"at_multiple": over_seeds([r["at_multiple"][name] for r in runs], list(FALLBACK_KEYS)),
                     "curve": [{"multiple": x, **over_seeds([r["curves"][name][i] for r in runs], list(FALLBACK_KEYS))}
                               for i, x in enumerate(multiples)]}
    return {"fallback": out}


def _risk(view: Layout) -> dict | None:
    """One seed's risk results in the claims module's shape, or None where the seed has none (no tau)."""
    if not (view.risk_dir / "safety.json").exists():
        return None
    safety = read_json(view.risk_dir / "safety.json", partial(made_by, "risk"), types={"inside": dict, "outside": dict})
    sweep = read_json(view.risk_dir / "classification.json", partial(made_by, "risk"), types={"tau": float})
    best = sweep.get("best_threshold_balanced_accuracy", sweep.get("best_threshold"))
    return {
        "tau": sweep["tau"],
        "safety": {g: {k: safety[g].get(k) for k in (*SAFETY_KEYS, "n", "metres")} for g in ("inside", "outside")},
        "classification": {"best_threshold_balanced_accuracy": best,
                           "on_edge": bool(sweep.get("on_edge", sweep.get("optimum_on_edge", False)))},
    }
