"""Stage `risk`: what tau means (python -m pipeline.risk).

With the final HG-DAgger novice and tau' = eval.tau_multiple * tau:
- safety (paper Table I): rollouts from initialisations in P-hat n S and P-hat' n S;
- risk maps (Fig. 7) at 3 tau', tau', tau'/3 around one ego pose;
- classification against threshold (Fig. 8): pixelwise free vs occupied over
  eval.classification.layouts random layouts, on thresholds log-spaced in absolute doubt over
  [eval.classification.threshold_min, eval.classification.threshold_max], eval.classification.thresholds_per_decade to a factor 10 (the same for every
  seed: not placed around its tau).
Maps sample headings the car can have (within the gate's max_heading, fitted by stage permitted) and
leave the pixels no arc reaches unclassified (eval.map.headings, eval.map.unreached).

Writes, in the seed's risk folder: safety.json (inside/outside: driving.summarise of each
group with n; ratios; tau, horizon_s, shortfall, tau_multiple), classification.json
(riskmap.classification_sweep with tau; an optimum on the grid's edge is flagged in
on_edge/warnings and printed as a warning), riskmap.npz (the example map).
"""

from __future__ import annotations

import sys

from hgd.evaluation.riskmap import (
    classification_sweep,
    map_poses,
    risk_map,
    threshold_grid,
)
from hgd.evaluation.safety import safety_evaluation, sample_initialisations
from hgd.algorithms.methods import tau_method
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json
from pipeline.runner import StageContext, run_stage
from pipeline.base.riskmaps import risk_map_to_bytes


def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev, protocol = C.world(cfg), C.evaluation(cfg), C.protocol(cfg)
    novice = ctx.novice(tau_method(protocol.methods), protocol.epochs)  # the final novice of the method that learns tau
    learned = ctx.tau()
    if learned is None:  # HG-DAgger's gate never fired for this seed: there is no tau to evaluate
        note = f"seed {layout.seed} has no tau (empty intervention log): no risk evaluation"
        write_json(layout.risk_dir / "none.json", {"tau": None, "note": note})
        print(f"warning: risk: {note}", file=sys.stderr)
        return {"tau": None, "note": note}
    tau = learned * ev.tau_multiple

    with ctx.progress(2 * ev.safety.samples, "risk: safety rollouts", unit="rollout") as bar:
        sample = sample_initialisations(novice, world, tau, ev.safety.samples, ev.layout_seed + 2, ev)
        safety = safety_evaluation(novice, world, sample, ev.safety.horizon_s, ev,
                                   progress=lambda k: bar.update(k - bar.n))
    safety["shortfall"] = sample.shortfall
    safety["tau_multiple"] = ev.tau_multiple

    max_heading = ctx.gate().max_heading  # P fitted to this seed's expert (stage permitted)
    (map_layout, pose), = map_poses(world, 1, ev.layout_seed + 3, ev)
    example = risk_map(novice, world, map_layout, pose, ev, max_heading=max_heading)

    grid = ev.classification
    thresholds = threshold_grid(grid.threshold_min, grid.threshold_max, grid.thresholds_per_decade)
    with ctx.progress(ev.classification.layouts, "risk: classification maps", unit="map") as bar:
        sweep = classification_sweep(novice, world, ev.classification.layouts, ev.layout_seed + 4, thresholds, ev,
                                     progress=lambda k: bar.update(k - bar.n), tau=tau, max_heading=max_heading)
    for warning in sweep["warnings"]:
        print(f"warning: risk (seed {layout.seed}): {warning}", file=sys.stderr)
    out = layout.risk_dir
    write_json(out / "safety.json", safety)
    write_json(out / "classification.json", {**sweep, "tau": tau})
    write_bytes(out / "riskmap.npz", risk_map_to_bytes(example))
    return {
        "tau": tau,
        "learned_tau": learned,
        "inside": {k: safety["inside"][k] for k in ("n", "collision_rate", "departure_rate", "departure_duration_s")},
        "outside": {k: safety["outside"][k] for k in ("n", "collision_rate", "departure_rate", "departure_duration_s")},
        "ratios": safety["ratios"],
        "best_threshold": sweep["best_threshold"],
        "best_threshold_balanced_accuracy": sweep["best_threshold_balanced_accuracy"],
        "best_threshold_macro_f1": sweep["best_threshold_macro_f1"],
        "on_edge": sweep["on_edge"],
    }


if __name__ == "__main__":
    run_stage("risk", run)
