"""The condition study's summary: study.json's entries, the main effects over the factorial
conditions, study.md (conditions x claims, the designs) and study.png (final rates per condition)."""

from __future__ import annotations

import io

from hgd.algorithms.methods import ALL_METHODS, BC, HGDAGGER, PAPER_METHODS, display_name
from hgd.evaluation.claims import CLAIMS
from hgd.evaluation.effects import (
    EFFECT_RULE,
    best_other_difference,
    claim_counts,
    main_effects,
)
from hgd.evaluation.stats import CLAIM_VERDICTS, verdict_word
from pipeline.reporting.study import BEST_OTHER, designs_text, effect_cell

PAPER = tuple(reversed(PAPER_METHODS))  # HG-DAgger first: it is compared with the best of the others


def summary_entry(cond: dict, results: dict) -> dict:
    return {
        "name": cond["name"],
        "overrides": cond["overrides"],
        "levels": cond["levels"],
        "methods": {m: {"final": d["final"], "learning_curve": d["learning_curve"], "training": d.get("training")}
                    for m, d in results["methods"].items()},
        "claims": results.get("claims", {}),
        "world": results.get("world"),  # expert_outside_p, P's fitted limits, S's numbers (pipeline.reporting.results)
        "safety": results.get("safety"),
        "tau": results.get("tau"),
        "git_commit": results.get("git_commit"),  # the code that computed it (its report stage's HEAD)
        "hgd_sha256": results.get("hgd_sha256"),  # its hgd sources (None in a condition's report made before it)
    }


def _per_seed(entry: dict | None, n: int) -> list:
    return list(entry["per_seed"]) if isinstance(entry, dict) and entry.get("per_seed") else [None] * n


def effects(study: dict, factors: dict[str, list[str]]) -> dict:
    """Main effects (hgd.evaluation.effects) over the factorial conditions: each method's final
    collision rate, departure rate and progress, HG-DAgger's labels gathered, and HG-DAgger − the
    other method with the lower mean collision rate, paired per seed; claim counts per level."""
    design = [c for c in study["conditions"] if c.get("levels")]
    if not design or not factors:
        return {}
    n = len(study["seeds"])
    series: dict[str, list] = {}
    for m in present(design):
        for key in ("collision_rate", "departure_rate", "progress"):
            series[f"{m}.{key}"] = [_per_seed(c["methods"].get(m, {}).get("final", {}).get(key), n) for c in design]
    series[f"{HGDAGGER}.labels"] = [_per_seed((c["methods"].get(HGDAGGER, {}).get("training") or {}).get("labels"), n)
                                 for c in design]
    best = []
    if all(m in c["methods"] for c in design for m in PAPER):
        best = [best_other_difference(_per_seed(c["methods"][HGDAGGER]["final"]["collision_rate"], n),
                                      {m: _per_seed(c["methods"][m]["final"]["collision_rate"], n) for m in PAPER[1:]})
                for c in design]
        series[BEST_OTHER] = [d for _, d in best]
    levels = [c["levels"] for c in design]
    return {"rule": EFFECT_RULE, "factors": [[f, list(pair)] for f, pair in factors.items()],  # a list: keeps the order
            "conditions": [c["name"] for c in design],
            "best_other": {c["name"]: b for c, (b, _) in zip(design, best)},
            "quantities": {q: main_effects(levels, v, factors) for q, v in series.items()},
            "claims": claim_counts(levels, [{k: c["claims"].get(k, {}) for k in CLAIMS} for c in design],
                                   factors, CLAIMS)}


def render_effects(fx: dict) -> list[str]:
    """study.md's "Main effects" and "Claims by factor level" tables (nothing without a factorial design)."""
    if not fx:
        return []
    factors = dict(fx["factors"])
    lines = ["## Main effects", "", f"{fx['rule']} Over the {len(fx['conditions'])} factorial conditions; "
             "the best other method is the one with the lower mean collision rate in the condition.", "",
             "| quantity | " + " | ".join(f"{f}: {hi} − {lo}" for f, (lo, hi) in factors.items()) + " |",
             "|---|" + "---|" * len(factors)]
    lines += [f"| {q} | " + " | ".join(effect_cell(per[f]) for f in factors) + " |" for q, per in fx["quantities"].items()]
    # a claim's verdict is holds / fails / undecided; an older study's "equivalent" claims are counted after them
    seen = {w for per_level in fx["claims"].values() for counts in per_level.values() for c in counts.values() for w in c}
    words = (*CLAIM_VERDICTS, *sorted(seen - set(CLAIM_VERDICTS)))
    lines += ["", "## Claims by factor level", "", "Conditions where the claim " + " / ".join(
                  "is undecided" if w == "undecided" else (w if w in ("holds", "fails") else f"is {w}") for w in words)
              + ".", "", "| factor = level | " + " | ".join(CLAIMS) + " |", "|---|" + "---|" * len(CLAIMS)]
    for f, per_level in fx["claims"].items():
        for lv, counts in per_level.items():
            lines.append(f"| {f} = {lv} | " + " | ".join(
                "/".join(str(counts[k].get(w, 0)) for w in words) for k in CLAIMS) + " |")
    return lines + [""]


def present(conds: list[dict]) -> list[str]:
    """The methods run in any of the conditions: the paper's (HG-DAgger first), then the others in the registry's order."""
    return [m for m in (*PAPER, *(m for m in ALL_METHODS if m not in PAPER)) if any(m in c["methods"] for c in conds)]


def render(study: dict) -> str:
    methods = present(study["conditions"])
    lines = ["# Where the claims hold", "",
             f"Each condition: the main job's configuration with its overrides, its methods over training seeds "
             f"{', '.join(map(str, study['seeds']))}; verdicts by the report's rule (95 % intervals of paired per-seed "
             "differences). Final rates are means over seeds; – where the condition did not run the method; a claim "
             "shows – where the condition did not run all three methods the claims compare (BC, DAgger, HG-DAgger).", "",
             designs_text(study.get("designs") or {}), "",
             "| condition | " + " | ".join(CLAIMS) + " | " + " | ".join(f"{display_name(m)} coll./m" for m in methods)
             + " | HG-DAgger progress | BC lane-line share | expert outside P |",
             "|---|" + "---|" * (len(CLAIMS) + len(methods) + 3)]
    for c in study["conditions"]:
        paper = set(PAPER_METHODS) <= set(c["methods"])  # else every claim is undecidable, not undecided
        cells = [verdict_word(c["claims"].get(k, {})) if paper else "–" for k in CLAIMS]
        rates = [_mean(c, m, "collision_rate") for m in methods]
        outside = ((c.get("world") or {}).get("expert_outside_p") or {}).get("mean")
        lines.append(f"| {c['name']} | " + " | ".join(cells) + " | " + " | ".join(rates) + f" | "
                     f"{_mean(c, HGDAGGER, 'progress')} | {_mean(c, BC, 'lane_line_share')} | "
                     f"{'–' if outside is None else f'{outside:.2%}'} |")
    lines += ["", *render_effects(study.get("effects") or {}), "Overrides per condition:", ""]
    lines += [f"- **{c['name']}**: `{' '.join(c['overrides']) or '(main job)'}`" for c in study["conditions"]]
    return "\n".join(lines) + "\n\n![final rates per condition](study.png)\n"


def _mean(cond: dict, m: str, key: str) -> str:
    entry = cond["methods"].get(m, {}).get("final", {}).get(key)
    mean = entry.get("mean") if isinstance(entry, dict) else None
    return "–" if mean is None else f"{mean:.2g}"


def figure(study: dict) -> bytes:
    from matplotlib.figure import Figure

    from hgd.evaluation.plots import method_style

    conds = study["conditions"]
    methods = [m for m in ALL_METHODS if any(m in c["methods"] for c in conds)]  # the registry's order
    fig = Figure(figsize=(12, 1.2 + 0.32 * len(conds)), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    for ax, key in zip(axes, ("collision_rate", "departure_rate", "progress")):
        for k, m in enumerate(methods):
            name, colour, marker = method_style(m)
            ys = [i + (k - (len(methods) - 1) / 2) * 0.16 for i in range(len(conds))]
            xs, lo, hi = [], [], []
            for c in conds:
                e = c["methods"].get(m, {}).get("final", {}).get(key) or {}
                mean = e.get("mean")
                xs.append(float("nan") if mean is None else mean)
                ci = e.get("ci") or [mean, mean]
                lo.append(0 if mean is None or ci[0] is None else mean - ci[0])
                hi.append(0 if mean is None or ci[1] is None else ci[1] - mean)
            ax.errorbar(xs, ys, xerr=[lo, hi], fmt=marker, color=colour, label=name, capsize=2, markersize=4)
        ax.set_xlabel({"collision_rate": "collisions per metre", "departure_rate": "road departures per metre",
                       "progress": "fraction of the road completed"}[key])
        ax.grid(alpha=0.3)
    axes[0].set_yticks(range(len(conds)), [c["name"] for c in conds], fontsize="small")
    axes[0].invert_yaxis()
    axes[-1].legend(fontsize="small")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


