"""Stage `fallback`: the paper's future work at test time (python -m pipeline.fallback method=M).

The method's final novice drives the paper drive's test episodes (hgd.evaluation.episodes
.final_episodes: eval.final.layouts layouts, eval.final.samples samples in all, the same for every
method and seed; every policy's drives stepped together) under a doubt-gated hierarchical controller (hgd.evaluation.fallback): above
multiple x tau a fallback takes over, below min(1, multiple) x tau (after eval.fallback.hold_s)
it hands back. tau is this training seed's learned HG-DAgger threshold (the only learned risk
threshold, applied to every method's novice). Both fallbacks -- "brake" (a stop in lane) and
"expert" (the ideal scripted expert as a safety driver) -- over the multiples of
eval.fallback.multiples and at eval.fallback.tau_multiple. The novice alone is stage evaluate's
final.json paper_drive (the same drives: a fallback that never engages changes nothing).

Writes, in the seed's fallback folder of the method: fallback.json {tau, hold_s, tau_multiple,
curves: {brake: [point per multiple], expert: [...]}, at_multiple: {brake: point, expert: point}},
each point hgd.evaluation.fallback.fallback_summary with multiple, engage and release; a seed
without a tau (HG-DAgger's gate never fired) writes {"tau": null, "note"}.
"""

from __future__ import annotations

import sys

from hgd.evaluation.driving import final_episodes
from hgd.evaluation.fallback import FALLBACKS, fallback_curves
from pipeline.base import config as C
from pipeline.base.atomic import write_json
from pipeline.runner import StageContext, run_stage


def run(ctx: StageContext, method: str) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev, epochs = C.world(cfg), C.evaluation(cfg), C.protocol(cfg).epochs
    out = layout.fallback(method)
    tau = ctx.tau()
    if tau is None or tau == 0:  # a fallback engaging above 0 x doubt would never hand back: nothing to learn
        note = (f"seed {layout.seed} has no positive tau (HG-DAgger's intervention log is empty or all zero): "
                "no fallback evaluation")
        write_json(out, {"tau": None, "note": note})
        print(f"warning: fallback: {note}", file=sys.stderr)
        return {"tau": None}
    novice = ctx.novice(method, epochs)
    episodes = final_episodes(world, ev)
    multiples = sorted({*ev.fallback.multiples, ev.fallback.tau_multiple})
    ideal = C.preset_human("ideal")  # the expert fallback's safety driver: the `ideal` preset's person
    with ctx.progress(len(FALLBACKS) * len(multiples) * len(episodes), f"fallback {method}", unit="drive") as bar:
        curves = fallback_curves(novice, world, episodes, ev, tau, multiples, FALLBACKS,
                                 driver=C.expert_setup(cfg).driver, person=ideal, hold_s=ev.fallback.hold_s,
                                 progress=lambda k: bar.update(k - bar.n))
    at = {f: next(p for p in curve if p["multiple"] == ev.fallback.tau_multiple) for f, curve in curves.items()}
    write_json(out, {"tau": tau, "hold_s": ev.fallback.hold_s, "tau_multiple": ev.fallback.tau_multiple,
                     "curves": curves, "at_multiple": at})
    return {f"{f}.{k}": p[k] for f, p in at.items()
            for k in ("collision_rate", "departure_rate", "stall_rate", "progress", "fallback_share")}


if __name__ == "__main__":
    run_stage("fallback", run, takes=("method",))
