"""Stage `rollout`: D_i and I_i for one method and epoch (python -m pipeline.rollout method=M epoch=I).

pi_i = gate ? expert : N_i; the gate is the method's (hgd.algorithms.methods), built once here from
the inputs its needs name, loaded as the stage table's ARTIFACTS say (pipeline.stages.gate_inputs).
With expert.kind keyboard or joystick the expert is a real person: the stage runs their session
(pipeline.person), which writes the rollouts completed so far after each one.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from hgd.algorithms.burden import burden, takeovers_by_cause
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.thrifty import threshold_refits
from hgd.errors import ConfigError
from hgd.protocol import (
    interventions_per_metre,
    make_gate,
    rollout_epoch,
)
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, label_progress, run_stage, warn_short
from pipeline.person import person_collection
from pipeline.base.readers import read_novice
from pipeline.stages import gate_inputs


def run(ctx: StageContext, method: str, epoch: int, novice_path: Path | None = None) -> dict:
    """novice_path (pipeline.collect's novice=...) drives with that N_i instead of the layout's."""
    if epoch < 1:
        raise ConfigError(f"pipeline.rollout: epochs start at 1 (epoch 0 is the seed stage), got epoch={epoch}")
    cfg = ctx.cfg
    run_config, setup_method = C.run_config(cfg), C.method_setup(cfg, method)
    entry = get_method(method)
    novice = None
    if entry.novice_drives:  # N_i
        novice = read_novice(novice_path, "train") if novice_path else ctx.novice(method if epoch > 1 else None, epoch - 1)
    inputs = gate_inputs(ctx, method, epoch)  # what the method's gate reads (its needs)
    protocol, setup = run_config.protocol, run_config.expert
    path = ctx.layout.rollout(method, epoch)
    session: dict = {}
    if not setup.is_person:
        setup = dataclasses.replace(setup, gate=ctx.gate())  # P fitted to this seed's expert (stage permitted)
        run_config = dataclasses.replace(run_config, expert=setup)
        gate = make_gate(run_config.world, setup, setup_method, epoch, inputs)
        with ctx.progress(protocol.labels_per_epoch, f"rollout {method} epoch {epoch}") as bar:
            records = rollout_epoch(run_config, gate, novice, epoch, progress=label_progress(bar))
        warn_short(f"rollout {method} epoch {epoch}", cfg.seed, records.n_labels, protocol.labels_per_epoch,
                   "protocol.max_steps_per_epoch", protocol.max_steps_per_epoch)
    else:
        records, session = person_collection(ctx, setup, setup_method, novice, epoch, labels=protocol.labels_per_epoch,
                                             max_steps=protocol.max_steps_per_epoch, path=path, inputs=inputs)
    write_bytes(path, records.to_bytes())
    metrics = {**records.summary(), **burden(records, run_config.world.dt),
               **{f"takeovers_{c}": n for c, n in takeovers_by_cause(records, entry.causes).items()}}
    metrics["interventions_per_m"] = interventions_per_metre(records)
    if entry.reads_schedule:
        metrics["beta"] = setup_method.schedule(epoch)
    if entry.refits:  # the threshold refits of this epoch (ThriftyDAgger: after every 175-step segment)
        metrics["threshold_refits"] = threshold_refits(records, setup_method.robot)
    return {**metrics, **session}


if __name__ == "__main__":
    run_stage("rollout", run, takes=("method", "epoch"))
