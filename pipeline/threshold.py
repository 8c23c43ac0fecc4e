"""Stage `threshold`: tau <- mean of the final 25 % of HG-DAgger's intervention log (python -m pipeline.threshold)."""

from __future__ import annotations

from hgd.algorithms.methods import display_name, tau_method
from hgd.protocol import MethodSetup, threshold_of
from pipeline.base import config as C
from pipeline.base.atomic import write_json
from pipeline.runner import StageContext, run_stage


def run(ctx: StageContext) -> dict:
    protocol = C.protocol(ctx.cfg)
    method, epochs = tau_method(protocol.methods), protocol.epochs  # the method that learns tau (HG-DAgger)
    rollouts = [ctx.rollout(method, i) for i in range(1, epochs + 1)]
    fit = threshold_of(MethodSetup(method), rollouts)
    if fit is None:  # the gate never fired: no tau for this seed; the risk evaluation says so
        result = {"tau": None, "interventions": 0, "used": 0, "note": f"{display_name(method)}'s gate never fired in "
                  f"{epochs} epochs: the intervention log is empty, so this seed has no tau", "log": []}
    else:
        result = {"tau": fit.tau, "interventions": fit.interventions, "used": fit.used, "note": fit.note,
                  "log": [float(v) for v in fit.log]}
    write_json(ctx.layout.threshold(), result)
    return {k: v for k, v in result.items() if k != "log"}


if __name__ == "__main__":
    run_stage("threshold", run)
