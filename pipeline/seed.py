"""Stage `seed`: D_BC, the expert's labels from driving alone (python -m pipeline.seed)."""

from __future__ import annotations

from hgd.protocol import collect_seed_data
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, label_progress, run_stage, warn_short


def run(ctx: StageContext) -> dict:
    protocol = C.protocol(ctx.cfg)
    with ctx.progress(protocol.seed_labels, "seed: D_BC labels") as bar:
        records = collect_seed_data(C.world(ctx.cfg), C.expert_setup(ctx.cfg), protocol.seed_labels, ctx.cfg.seed,
                                    max_steps=protocol.max_seed_steps, progress=label_progress(bar))
    warn_short("seed", ctx.cfg.seed, records.n_labels, protocol.seed_labels, "protocol.max_seed_steps",
               protocol.max_seed_steps)
    write_bytes(ctx.layout.dataset(None, 0), records.to_bytes())
    return records.summary()


if __name__ == "__main__":
    run_stage("seed", run)
