"""A person's data, and a novice trained on it, one epoch per command.

    python -m pipeline.collect expert=keyboard epoch=0                   # D_BC by the person, then N_1
    python -m pipeline.collect expert=keyboard method=hgdagger epoch=1   # D_1, I_1 with N_1, then D, N_2
    python -m pipeline.collect expert=joystick method=dagger epoch=2 novice=path/to/novice.safetensors

Composes conf/ with Hydra overrides (group choices like expert=joystick work here; the DVC
stages read params.yaml instead), opens the session window and waits for the person. The
data goes where and how the pipeline's own stages put it, under root=DIR (default
outputs/person, apart from the DVC-tracked outputs): epoch 0 is the seed stage (the person
drives alone for protocol.seed_labels labels), epoch i the rollout stage of `method`, each
completed rollout written at once, atomically. Then (train=true, the default) the aggregate
and train stages make D and the next novice in the same root. novice=PATH drives with that
N_i instead of root's. A session is one run of the protocol: its files are named by the
first of protocol.seeds (seed_1 by default). To start a person's epochs from the simulated
expert's D_BC and N_1, copy outputs/seed/ into root first.

The window marks tau on the doubt bar: expert.session.threshold, or when that is null the
threshold stage's tau for the seed (root/threshold/, else outputs/threshold/; see
pipeline.person.person_session); expert.session.show_threshold=false hides it. The console
shows the labels collected and the rollout under way.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hgd.algorithms.methods import ALL_METHODS, BC, Need
from hgd.algorithms.methods import method as get_method
from hgd.errors import HgdError
from hgd.protocol import MethodSetup
from pipeline.base import config as C
from pipeline import person, train
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, relative, run_guarded
from pipeline.base.config import ROOT
from pipeline.base.errors import fail
from pipeline.base.layout import Layout
from pipeline.stages import epoch_stages

ARGS = ("method", "epoch", "novice", "root", "train")


def seed(ctx: StageContext) -> dict:
    """The seed stage with a person: D_BC from their driving alone (BC mode, epoch 0)."""
    protocol = C.protocol(ctx.cfg)
    path = ctx.layout.dataset(None, 0)
    records, session = person.person_collection(
        ctx, C.expert_setup(ctx.cfg), MethodSetup(BC), None, 0, labels=protocol.seed_labels,
        max_steps=protocol.max_seed_steps, path=path)
    write_bytes(path, records.to_bytes())
    return {**records.summary(), **session}


def main(argv: list[str] | None = None, *, show_progress: bool = True) -> dict[str, dict]:
    """Returns each stage's metrics by stage id (also written to root/metrics/<id>.json)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = dict(a.split("=", 1) for a in argv if a.split("=", 1)[0] in ARGS)
    overrides = [a for a in argv if a.split("=", 1)[0] not in ARGS]
    try:
        if "epoch" not in args:
            raise HgdError("pipeline.collect needs epoch=I (0: the seed data D_BC) and, for I >= 1, method=M")
        if not args["epoch"].isdigit():
            raise HgdError(f"epoch must be a whole number >= 0 (0: the seed data D_BC), got {args['epoch']!r}")
        epoch = int(args["epoch"])
        method = args.get("method")
        if epoch >= 1 and method is None:
            raise HgdError(f"pipeline.collect epoch={epoch} needs method={'|'.join(ALL_METHODS)}")
        if method is not None:
            get_method(method)  # an unknown name is refused, listing the known ones
            if "novice" in args and Need.CRITIC in get_method(method).needs:
                raise HgdError(f"novice= with method={method}: its critic stage trains on the layout's N_i, which "
                               "novice= would not replace; copy that novice into root instead")
        cfg = C.compose([*overrides, *([f"method={method}"] if method else [])])
        if len(cfg.protocol.seeds) != 1:  # a person's session is one run: the first training seed names it
            cfg = C.compose([*overrides, *([f"method={method}"] if method else []), f"protocol.seeds=[{cfg.protocol.seeds[0]}]"])
        if not C.expert_setup(cfg).is_person:
            raise HgdError("pipeline.collect is for a person: add expert=keyboard or expert=joystick "
                           "(the simulated expert's data comes from `dvc repro`)")
        train_after = args.get("train", "true").lower() in ("1", "true", "yes")
    except (HgdError, ValueError) as exc:
        fail(exc)
    layout = Layout(Path(args.get("root", ROOT / "outputs" / "person")))
    novice = Path(args["novice"]) if "novice" in args else None
    if epoch == 0:
        stages = [("seed", seed, {}), ("train-0", train.run, {"epoch": 0})]
    else:
        stages = [(sid, fn, {**args, "novice_path": novice} if sid.startswith("rollout-") else args)
                  for sid, fn, args in epoch_stages(method, epoch, cfg.protocol.epochs)]
    if not train_after:  # up to the person's own data: the seed, or the epoch's rollout (after its critic)
        stages = stages[:next(k for k, (sid, _, _) in enumerate(stages) if sid.split("-")[0] in ("seed", "rollout")) + 1]
    results = run_guarded(stages, cfg, layout, show_progress=show_progress)
    print(f"person's data and novice under {relative(layout.root)}")
    return results


if __name__ == "__main__":
    main()
