"""The report's sections beyond the paper: the robot-gated methods beside HG-DAgger, and the
doubt-gated fallback at test time (the paper's future work). Plain functions of results.json's
content (pipeline.reporting.results) returning markdown lines; verdicts are paired over seeds
(hgd.evaluation.stats.paired_verdict: a difference holds when its 95 % interval excludes 0).
"""

from __future__ import annotations

from typing import Any

from hgd.algorithms.methods import HGDAGGER, PAPER_METHODS, REGISTRY, display_name, method
from hgd.evaluation.stats import paired_verdict
from pipeline.reporting.markdown import fmt, interval, table

RATES = (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"), ("stall_rate", "stalls /m"),
         ("progress", "progress"))
BURDEN = (("labels", "labels"), ("expert_share", "expert share"), ("context_switches_per_km", "switches /km"))
THRESHOLDS = ("alpha", "tau_doubt", "tau_discrepancy")  # the RobotGateConfig keys that set a gate's thresholds
WORDS = {"less": {True: "lower", False: "higher"}, "greater": {True: "higher", False: "lower"}}


def per_seed(summary: dict | None) -> list[Any]:
    return list((summary or {}).get("per_seed") or [])


def difference(what: str, a: dict | None, b: dict | None, *, side: str = "less") -> str:
    """'<what> <lower|higher|not measurably different>: a - b = mean [lo, hi]' over paired seeds."""
    xa, xb = per_seed(a), per_seed(b)
    if not xa or len(xa) != len(xb):
        return f"{what}: not comparable (no per-seed values)"
    v = paired_verdict(xa, xb, side)
    if v["diff"]["ci"] == [0.0, 0.0] and v["diff"]["mean"] == 0:
        return f"{what} the same in every seed"
    word = WORDS[side].get(v["holds"], "not measurably different")
    return f"{what} {word} ({interval(v['diff'])})"


def robot_section(results: dict, cfg: Any = None) -> list[str]:
    """Each robot-gated method against HG-DAgger: final rates, progress and the expert's burden."""
    methods = results["methods"]
    robots = [m for m in methods if m not in PAPER_METHODS]
    if not robots:
        return []
    rows = [[display_name(m), *(interval(methods[m]["final"].get(k)) for k, _ in RATES),
             *(interval(methods[m]["training"].get(k)) for k, _ in BURDEN)] for m in methods]
    # a critic's own novice-only drives gather no label and need no expert: their own row, its burden 0
    rows += [[f"{display_name(m)}: its critic's drives", *("–" for _ in RATES),
              *(interval(d["training"]["critic_drives"].get(k)) for k, _ in BURDEN)]
             for m, d in methods.items() if "critic_drives" in d["training"]]
    lines = ["## Beyond the paper: robot-gated methods", "",
             "EnsembleDAgger (the novice drives while its doubt ≤ τ_d and its disagreement with the expert ≤ τ_c, "
             "each N_1's (1 − α) order statistic on held-out demonstrations unless set) and ThriftyDAgger as in its "
             "reference code (the novice asks for help on novelty — doubt above a quantile refit after every episode "
             "on its own states — or risk, a twin critic Q_R of success trained by TD backups; the expert hands back "
             "when ‖Δa‖² is below its mean on the demonstrations and Q_R is high) ran the same protocol on the same "
             "training seeds, starts and test layouts; they are in the driving, learning-curve and training tables "
             f"and in Figures 1, 2 and 6 {_thresholds(cfg)}. The README tables each adaptation beside the reference. "
             "Here each is set against HG-DAgger: the final novices' rates and progress (Table II's drives) and the "
             "expert's burden while gathering labels (epochs 1..K); the training section counts their takeovers by "
             "cause. Their training rollouts, like DAgger's, start at the lane centre.", "",
             table(["method", *(label for _, label in RATES), *(label for _, label in BURDEN)], rows), ""]
    hg = methods.get(HGDAGGER)
    if hg is None:
        return lines
    for m in robots:
        r = methods[m]
        parts = [difference(label, r["final"].get(k), hg["final"].get(k), side="greater" if k == "progress" else "less")
                 for k, label in RATES]
        parts += [difference(label, r["training"].get(k), hg["training"].get(k)) for k, label in BURDEN]
        lines.append(f"- **{display_name(m)} − HG-DAgger** (paired over seeds, 95 % interval): " + "; ".join(parts) + ".")
    return lines + [""]


def _thresholds(cfg: Any) -> str:
    """'(EnsembleDAgger's tau_d = ..., ...)' from the robot-gated methods' settings, or '' without them."""
    methods = {} if cfg is None else (cfg.get("methods") or {})
    keys = [(m, k) for m in methods if m in REGISTRY for k in method(m).robot_keys
            if k in THRESHOLDS and k in ((methods.get(m) or {}).get("robot") or {})]

    def value(v: Any) -> str:
        return "the rule" if v is None else fmt(float(v))

    return "(" + ", ".join(f"methods.{m}.robot.{k} = {value(methods[m]['robot'][k])}" for m, k in keys) + ")" if keys else ""


def fallback_section(results: dict, figure: str | None, hold_note: str = "") -> list[str]:
    """Each method's final novice alone and under the brake and expert fallbacks at the headline
    multiple, with paired verdicts, and the curve over the multiples (`figure`)."""
    methods = {m: d for m, d in results["methods"].items() if "fallback" in d}
    if not methods:
        if any(method(m).fits_tau for m in results["methods"]):  # a tau was to be learned
            return ["## A doubt-gated fallback at test time (the paper's future work)", "",
                    "Not evaluated: a training seed has no learned τ (HG-DAgger's gate never fired), or the fallback "
                    "stage did not run; the fallback needs every seed's τ.", ""]
        return []
    first = next(iter(methods.values()))["fallback"]
    k = first["tau_multiple"]
    lines = ["## A doubt-gated fallback at test time (the paper's future work)", "",
             f"The final novice drives the paper drive's test episodes (its own paper-comparable row of the driving "
             f"table, a small set: the fallback's expert drives are not batched); whenever its doubt exceeds {fmt(k)} × τ a fallback "
             f"takes over, and it hands back once the doubt is below min(1, multiple) × τ and it has driven at least "
             f"{fmt(first['hold_s'])} s (eval.fallback.hold_s{hold_note}). τ is the training "
             "seed's learned HG-DAgger threshold, the only learned risk threshold, applied to every method's novice. "
             "Fallbacks: *brake* (steer to the lane centre and stop: a minimal-risk manoeuvre, which never hands back "
             "where a standstill itself looks unfamiliar to the novice) and *expert* (the ideal scripted expert as a "
             f"safety driver). The headline multiple is {fmt(k)} (eval.fallback.tau_multiple; 1 is the learned τ "
             "itself, the edge of the paper's P̂); Figure 6 shows the other multiples.", ""]
    rows = []
    alone = {m: d.get("paper_drive", d["final"]) for m, d in methods.items()}  # the same episodes' drive
    for m, d in methods.items():
        rows.append([display_name(m), "none (the novice alone)", *(interval(alone[m].get(key)) for key, _ in RATES), "0"])
        for name in ("brake", "expert"):
            at = d["fallback"][name]["at_multiple"]
            rows.append([display_name(m), name, *(interval(at.get(key)) for key, _ in RATES),
                         interval(at.get("fallback_share"))])
    lines += [table(["method", "fallback", *(label for _, label in RATES), "fallback share"], rows), ""]
    for m, d in methods.items():
        parts = []
        for name in ("expert", "brake"):
            at = d["fallback"][name]["at_multiple"]
            parts.append(f"with the {name} fallback " + ", ".join(
                difference(label, at.get(key), alone[m].get(key), side="greater" if key == "progress" else "less")
                for key, label in RATES))
        lines.append(f"- **{display_name(m)}** (fallback − alone, paired over seeds): " + "; ".join(parts) + ".")
    lines.append("")
    if figure:
        lines += [f"![Fallback against the tau multiple]({figure})", "",
                  "*Figure 6. Each method's final novice under the expert (top) and brake (bottom) fallbacks against "
                  "the multiple of τ above which the fallback engages; means over seeds with 95 % intervals.*", ""]
    return lines
