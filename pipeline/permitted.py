"""Stage `permitted`: P's limits fitted to the expert's own driving on D_BC (python -m pipeline.permitted).

The rule is hgd.experts.permitted's (module docstring): max_heading from the expert's heading envelope,
the edge and obstacle tests loosened only as far as its own steps need; a limit set in the config
(expert.gate.<key>, a number) is used as given. Refuses, naming the limits, a P that leaves more than
0.1 % of the expert's D_BC steps outside. Writes the seed's permitted file: the gate settings every
rollout's human gate and the risk maps read, the limits fitted, and expert_outside_p (the share of the
expert's D_BC steps outside P, in results.json's world section).
"""

from __future__ import annotations

from hgd.protocol import fit_gate
from pipeline.base import config as C
from pipeline.base.atomic import write_json
from pipeline.runner import StageContext, run_stage


def run(ctx: StageContext) -> dict:
    fit = fit_gate(C.world(ctx.cfg), C.expert_setup(ctx.cfg), ctx.dataset(None, 0), f"seed {ctx.cfg.seed}: ")
    write_json(ctx.layout.permitted(), fit.to_dict())
    return {"expert_outside_p": fit.outside_share, "max_abs_heading": fit.max_abs_heading,
            **{k: getattr(fit.gate, k) for k in ("max_heading", "edge_margin", "lateral_margin", "ttc")}}


if __name__ == "__main__":
    run_stage("permitted", run)
