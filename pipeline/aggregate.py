"""Stage `aggregate`: D <- D u D_i (python -m pipeline.aggregate method=M epoch=I)."""

from __future__ import annotations

from hgd.errors import ConfigError
from hgd.protocol import aggregate
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, run_stage


def run(ctx: StageContext, method: str, epoch: int) -> dict:
    if epoch < 1:
        raise ConfigError(f"pipeline.aggregate: epochs start at 1 (epoch 0 is the seed stage), got epoch={epoch}")
    previous, new = ctx.dataset(method if epoch > 1 else None, epoch - 1), ctx.rollout(method, epoch)
    dataset = aggregate([previous, new])
    write_bytes(ctx.layout.dataset(method, epoch), dataset.to_bytes())
    return {"labels": dataset.n_labels, "added": new.n_labels}


if __name__ == "__main__":
    run_stage("aggregate", run, takes=("method", "epoch"))
