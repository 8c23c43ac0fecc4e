"""Stage `train`: N_{i+1} <- ensemble fit on D after epoch i (python -m pipeline.train method=M epoch=I).

epoch=0 trains N_1 on D_BC (shared by every method; method is then ignored). Beside each novice, fit.json
says how its fit went: epochs run, the cap, whether every member stopped early (before the cap), each
member's best epoch and the mean best validation MSE.
"""

from __future__ import annotations

import dataclasses

from hgd.errors import ConfigError
from hgd.protocol import train_novice, training_seed
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json
from pipeline.runner import StageContext, run_stage


def run(ctx: StageContext, epoch: int, method: str | None = None) -> dict:
    if epoch > 0 and method is None:
        raise ConfigError(f"pipeline.train epoch={epoch} needs method=...")
    owner = None if epoch == 0 else method
    dataset = ctx.dataset(owner, epoch)
    config = dataclasses.replace(C.ensemble(ctx.cfg), seed=training_seed(ctx.cfg.seed, owner, epoch))
    with ctx.progress(config.max_epochs, f"train N_{epoch + 1}", unit="epoch") as bar:
        def progress(done: int, val_loss: float) -> None:
            bar.update(done - bar.n)
            bar.set_postfix(val_mse=f"{val_loss:.4f}", refresh=False)
        novice, report = train_novice(dataset, config, progress=progress, world=C.world(ctx.cfg))
    fit = {"epochs_run": report.epochs_run, "max_epochs": config.max_epochs, "stopped_early": report.stopped_early,
           "best_epoch": list(report.best_epoch), "val_mse": sum(report.best_val_loss) / len(report.best_val_loss)}
    write_json(ctx.layout.fit_report(owner, epoch), fit)
    write_bytes(ctx.layout.novice(owner, epoch), novice.to_bytes())
    return {"labels": dataset.n_labels, **{k: fit[k] for k in ("epochs_run", "stopped_early", "val_mse")}}


if __name__ == "__main__":
    run_stage("train", run, takes=("epoch",), optional=("method",))
