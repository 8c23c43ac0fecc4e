"""The report's data: every seed's evaluation artifacts gathered into results.json.

results.json (the contract outside checks rely on):
  seeds                               the training seeds, in order
  methods.<m>.final.<metric>          {"mean", "ci": [lo, hi] | null, "per_seed": [...], "n"}
  methods.<m>.learning_curves         per seed, the learning curve N_1..N_{K+1}
  methods.<m>.learning_curve          mean over seeds, epoch by epoch, with 95 % half-widths
  methods.<m>.training.<metric>       data-gathering rollouts: labels, expert share, takeovers, ...
  reference.<human|ideal>.<metric>    the simulated human's and the ideal expert's own test drives
  risk                                per seed: tau, safety inside/outside P-hat, classification optimum
  safety.<inside|outside|ratios>.<k>  over seeds, as final
  claims.<R1|R2|R3|R4|final>          holds (true/false/null), statement, numbers, sentence
Intervals: hgd.evaluation.stats (95 % Student-t over seeds, clipped at 0 for non-negative
quantities, null with fewer than two seeds).
"""

from __future__ import annotations

import math
from typing import Any

from omegaconf import DictConfig

from hgd.algorithms.burden import burden
from hgd.algorithms.methods import ALL_METHODS, METHOD_NAMES
from hgd.algorithms.records import Records
from hgd.evaluation.claims import claims
from hgd.evaluation.stats import ratio_summary, seed_summary
from pipeline import config as C
from pipeline.artifacts import Layout, MissingArtifact, read_json, read_records

SAFETY_KEYS = ("collision_rate", "departure_rate", "departure_duration_s")
TRAINING_KEYS = ("labels", "rows", "expert_share", "takeovers", "collisions", "departures", "metres")
BURDEN_KEYS = ("interventions", "expert_time_s", "mean_intervention_s", "context_switches_per_km")
SIGNED = ("bhattacharyya_diff",)
FRACTIONS = ("progress", "expert_share")  # intervals clipped at 1 as well as 0  # quantities that may be negative (none of the final metrics today)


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
    """compare.json's distances of `method`: {"bhattacharyya": vs the simulated human, "bhattacharyya_ideal"}."""
    entry = compare.get(method)
    if isinstance(entry, dict):
        return {k: _value(entry.get(k)) for k in ("bhattacharyya", "bhattacharyya_ideal")}
    return {"bhattacharyya": _value(entry), "bhattacharyya_ideal": None}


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


def gather(cfg: DictConfig, layout: Layout) -> dict[str, Any]:
    """Read every seed's artifacts; return results.json's content (claims included)."""
    seeds = [int(s) for s in cfg.protocol.seeds]
    epochs = cfg.protocol.epochs
    views = [layout.for_seed(s) for s in seeds]
    world = C.world(cfg)
    methods = [m for m in ALL_METHODS if (views[0].evaluation(m) / "final.json").exists()]
    if not methods:
        raise MissingArtifact(f"no evaluation under {layout.root / 'eval'}: run the evaluate stages first")
    compares = [read_json(v.compare, "compare") for v in views]
    out: dict[str, Any] = {"seeds": seeds, "methods": {}}
    claim_input: dict[str, Any] = {"seeds": seeds, "methods": {}}
    for m in methods:
        finals, curves, training = [], [], []
        for v, compare in zip(views, compares):
            final = read_json(v.evaluation(m) / "final.json", f"evaluate (method={m})")
            finals.append({**final, **_bhattacharyya(compare, m)})
            curves.append(read_json(v.evaluation(m) / "curve.json", f"evaluate (method={m})"))
            rollouts = Records.concatenate([read_records(v.rollout(m, i), f"rollout (method={m} epoch={i})")
                                            for i in range(1, epochs + 1)])
            summary, load = rollouts.summary(), burden(rollouts, world.dt)
            training.append({**{k: summary.get(k) for k in TRAINING_KEYS}, **{k: load.get(k) for k in BURDEN_KEYS}})
        out["methods"][m] = {
            "final": over_seeds(finals),
            "learning_curves": curves,
            "learning_curve": mean_curve(curves),
            "training": over_seeds(training),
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
    if set(METHOD_NAMES) <= set(methods) and all(r is not None for r in risk):
        claim_input["risk"] = risk
        out["claims"] = claims(claim_input)
    else:
        why = "a paper method was not evaluated" if not set(METHOD_NAMES) <= set(methods) else "a seed has no risk evaluation"
        out["claims"] = {k: {"holds": None, "sentence": f"undecidable: {why}"} for k in ("R1", "R2", "R3", "R4", "final")}
    return out


def _risk(view: Layout) -> dict | None:
    """One seed's risk results in the claims module's shape, or None where the seed has none (no tau)."""
    if not (view.risk_dir / "safety.json").exists():
        return None
    safety = read_json(view.risk_dir / "safety.json", "risk", keys=("inside", "outside"))
    sweep = read_json(view.risk_dir / "classification.json", "risk", keys=("tau",))
    best = sweep.get("best_threshold_balanced_accuracy", sweep.get("best_threshold"))
    return {
        "tau": sweep["tau"],
        "safety": {g: {k: safety[g].get(k) for k in (*SAFETY_KEYS, "n", "metres")} for g in ("inside", "outside")},
        "classification": {"best_threshold_balanced_accuracy": best,
                           "on_edge": bool(sweep.get("on_edge", sweep.get("optimum_on_edge", False)))},
    }
