"""Stage `rollout`: D_i and I_i for one method and epoch (python -m pipeline.rollout method=M epoch=I).

pi_i = gate ? expert : N_i; the gate is the method's (bc, dagger with beta_i, hgdagger).
"""

from __future__ import annotations

from hgd.protocol import interventions_per_metre, make_gate, rollout_epoch
from pipeline import config as C
from pipeline.artifacts import read_novice, write_bytes
from pipeline.common import StageContext, label_progress, run_stage


def run(ctx: StageContext, method: str, epoch: int) -> dict:
    cfg = ctx.cfg
    protocol, world, setup, setup_method = C.protocol(cfg), C.world(cfg), C.expert_setup(cfg), C.method_setup(cfg, method)
    gate = make_gate(world, setup_method, epoch, setup)
    novice = None
    if gate.needs_novice:
        made_by = "train (epoch=0)" if epoch == 1 else f"train (method={method} epoch={epoch - 1})"
        novice = read_novice(ctx.layout.novice(method if epoch > 1 else None, epoch - 1), made_by)
    with ctx.progress(protocol.labels_per_epoch, f"rollout {method} epoch {epoch}") as bar:
        records = rollout_epoch(world, setup, setup_method, novice, epoch, labels=protocol.labels_per_epoch,
                                max_steps=protocol.max_steps_per_epoch, seed=cfg.seed, progress=label_progress(bar))
    write_bytes(ctx.layout.rollout(method, epoch), records.to_bytes())
    metrics = records.summary()
    metrics["interventions_per_m"] = interventions_per_metre(records)
    if method == "dagger":
        metrics["beta"] = gate.beta  # type: ignore[attr-defined]
    return metrics


if __name__ == "__main__":
    run_stage("rollout", run, takes=("method", "epoch"))
