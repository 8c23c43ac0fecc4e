"""The stage table: the one description of the pipeline's DAG (paper Algorithm 1 and its evaluation).

Each entry names a stage: the module whose `run(ctx, **args)` it calls, what it runs over (once,
each method of protocol.methods, or each (method, epoch)), the artifacts it reads and writes (as
folders of pipeline.base.layout.Layout, one file per training seed inside), the params it reads,
and whether it writes a metrics file. Everything else is derived from it:

- the DVC files (pipeline.dag, written by `python -m pipeline.params` beside params.yaml): one DVC
  stage per entry and item, named by its stage id (`rollout-dagger-2`), with its code deps; the
  shared stages (an item without a method) in the root dvc.yaml, each method's in its own file,
  `dvc_file(item)`, so that DVC rewrites a small lock after each stage;
- the in-process runs: a sweep job, a study condition (`job_stages`) and a person's epoch
  (`epoch_stages`) run the same functions in the table's order;
- the message of a missing input (`made_by`): which stage makes it and its command;
- the README's stage table (`python -m pipeline.stages` prints it; a test keeps the README's copy current).

Adding a stage is an entry here plus its module; adding a method is its registry entry
(hgd.algorithms.methods) plus its conf/method file.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from typing import Any

from hgd.algorithms.methods import Artifact, Need, tau_method
from hgd.algorithms.methods import method as get_method
from hgd.protocol.steps import EPOCH_STEPS
from pipeline.base.layout import Layout

ROOT = Path(__file__).resolve().parent.parent
DAGS = Path("pipeline/dags")  # <method>/dvc.yaml: a method's stages (and its lock), wdir the repository root
OUTPUTS = Layout(Path("outputs"))  # the DVC main job's tree, relative to the repository (dvc.yaml's paths)
PERSON_PRESETS = ("conf/expert/human.yaml", "conf/expert/ideal.yaml")  # stages that compose the `ideal` person


class Over(Enum):
    """What a stage runs over: each item is one DVC stage (and one run in a job)."""

    ONCE = "once"
    METHOD = "method"  # each method of protocol.methods
    EPOCH = "epoch"  # each (method, epoch) of protocol.methods x 1..protocol.epochs


@dataclass(frozen=True)
class Item:
    """One instance of a stage: its method and epoch where it runs over them (the run's epoch count K
    and methods for the stages that read them all)."""

    method: str | None
    epoch: int | None
    epochs: int
    methods: tuple[str, ...]

    @property
    def previous(self) -> tuple[str | None, int]:
        """(method, epoch) of what epoch i reads: epoch i-1 of the method, for i = 1 the shared D_BC and N_1."""
        assert self.epoch is not None
        return (self.method if self.epoch > 1 else None), self.epoch - 1


Paths = Callable[[Layout, Item], Sequence[Path]]


def _none(layout: Layout, item: Item) -> Sequence[Path]:
    return ()


@dataclass(frozen=True)
class Stage:
    name: str  # the stage's module under pipeline/ and the first part of its id
    desc: str
    reads: Paths = _none  # artifact folders (and files) it reads
    writes: Paths = _none  # artifact folders it writes (DVC outs)
    params: tuple[str, ...] = ()  # params.yaml keys it reads; "{method}" stands for the item's method
    over: Over = Over.ONCE
    args: dict = field(default_factory=dict)  # fixed arguments of its run (train-0: epoch=0)
    fits_tau: bool = False  # runs only where a method of the run learns tau (the threshold and what reads it)
    metrics: bool = True  # writes outputs/metrics/<id>.json
    headline: bool = False  # that file is what `dvc metrics show` shows (the report's); others are plain outs
    cached: bool = True  # DVC caches its outs (the report's live in git)
    files: tuple[str, ...] = ()  # files outside outputs/ it reads (params.yaml, conf presets)
    shows: str = ""  # the README table's line: what it makes
    needs: Need | None = None  # runs only for the methods whose gate needs this (the critic: ThriftyDAgger)

    def runs_for(self, method: str | None) -> bool:
        return self.needs is None or method is None or self.needs in get_method(method).needs

    @property
    def module(self) -> str:
        return f"pipeline.{self.name}"

    def stage_id(self, item: Item) -> str:
        """The id of this stage's run for `item` (stage_id)."""
        return stage_id(self.name, item.method, item.epoch if item.epoch is not None else self.args.get("epoch"))

    def arguments(self, item: Item) -> dict:
        extra = {"method": item.method} if item.method is not None else {}
        return {**extra, **({"epoch": item.epoch} if item.epoch is not None else {}), **self.args}

    def command(self, item: Item) -> str:
        return " ".join(["python -m", self.module, *(f"{k}={v}" for k, v in self.arguments(item).items())])

    def target(self, item: Item) -> str:
        """What `dvc repro` takes from the repository root to run this stage (and what it reads, where stale)."""
        sid = self.stage_id(item)
        return sid if item.method is None else f"{dvc_file(item).as_posix()}:{sid}"


def stage_id(name: str, method: str | None, epoch: int | None) -> str:
    """A stage run's id (`rollout-dagger-2`, `train-0`, `report`): its DVC stage name, its metrics file's name
    and its key in a job's results."""
    return "-".join(str(p) for p in (name, method, epoch) if p is not None)


def dvc_file(item: Item) -> Path:
    """The DVC file of an item's stage, relative to the repository: dvc.yaml for the shared stages (those
    without a method: D_BC, P, N_1 and those that read every method), pipeline/dags/<method>/dvc.yaml for
    a method's own."""
    return Path("dvc.yaml") if item.method is None else DAGS / item.method / "dvc.yaml"


# -- what each stage reads and writes, as Layout folders --------------------------------------
def _epochs(item: Item) -> range:
    return range(1, item.epochs + 1)


# -- what a gate reads: each Need's artifacts (hgd.algorithms.methods), as DVC deps and as loads ------
# an artifact's Layout folder (its DVC dep: the folder of every seed's file) and the StageContext
# method that loads one seed's, by (method, epoch)
ARTIFACTS: dict[Artifact, tuple[Callable[[Layout, str | None, int], Path], str]] = {
    Artifact.NOVICE: (Layout.novices_dir, "novice"),
    Artifact.DATASET: (Layout.datasets_dir, "dataset"),
    Artifact.ROLLOUT: (Layout.rollouts_dir, "rollout"),
    Artifact.CRITIC: (Layout.critics_dir, "critic"),
}


def _needs(method: str) -> list[Need]:
    return sorted(get_method(method).needs, key=lambda n: n.key)


def _gate_inputs(layout: Layout, item: Item) -> list[Path]:
    """The folders of what the method's gate reads in the item's epoch (its needs)."""
    return [ARTIFACTS[n.artifact][0](layout, m, e) for n in _needs(item.method) for m, e in n.owners(item.method, item.epoch)]


def gate_inputs(ctx: Any, method: str, epoch: int) -> dict[Need, Any]:
    """What the method's gate reads in `epoch`, loaded for ctx's seed (a pipeline.runner.StageContext)."""
    def load(artifact: Artifact, owner: str | None, e: int) -> Any:
        return getattr(ctx, ARTIFACTS[artifact][1])(owner, e)

    return {n: n.gather(method, epoch, load) for n in _needs(method)}


def _critic_inputs(layout: Layout, item: Item) -> list[Path]:
    """The critic of epoch i reads N_i, D_BC, the method's rollouts and critics (with their episodes) of epochs 1..i-1."""
    earlier = range(1, item.epoch)
    return [layout.novices_dir(*item.previous), layout.datasets_dir(None, 0),
            *(layout.rollouts_dir(item.method, j) for j in earlier), *(layout.critics_dir(item.method, j) for j in earlier)]


def _tau(item: Item) -> list[str]:
    """The method of the run whose intervention log gives tau (hgd.algorithms.methods.tau_method), if any."""
    method = tau_method(item.methods)
    return [method] if method else []


def _unique(paths: list[Path]) -> list[Path]:
    return list(dict.fromkeys(paths))


def _trained(layout: Layout, item: Item) -> list[Path]:
    """Every novice of the method and the data each was trained on: N_1 .. N_{K+1}, D_BC .. D."""
    owners = [(None, 0), *((item.method, i) for i in _epochs(item))]
    return [p for m, i in owners for p in (layout.novices_dir(m, i), layout.datasets_dir(m, i))]


# what draws a rollout's or the critic's random starts (protocol.starts = random): S and its recovery check
START_SET_PARAMS = ("protocol.starts", "eval.start_set")
ROLLOUT_PARAMS = ("protocol.seeds", "env", "expert",
                  "protocol.epochs",  # the linear beta schedule spans the epochs
                  "protocol.labels_per_epoch", "protocol.max_steps_per_epoch",
                  *START_SET_PARAMS, "methods.{method}")

TABLE: tuple[Stage, ...] = (
    Stage("seed", "D_BC: the expert drives alone",
          writes=lambda lay, it: [lay.datasets_dir(None, 0)],
          params=("protocol.seeds", "env", "expert", "protocol.seed_labels", "protocol.max_seed_steps"),
          shows="expert drives alone -> D_BC"),
    Stage("permitted", "P: the permitted set's limits fitted to the expert's own driving on D_BC (hgd.experts.permitted)",
          reads=lambda lay, it: [lay.datasets_dir(None, 0)], writes=lambda lay, it: [lay.permitted_dir],
          params=("protocol.seeds", "env", "expert.gate"), shows="P <- the expert's envelope on D_BC"),
    Stage("train", "N_1 <- ensemble fit on D_BC (shared by every method)", args={"epoch": 0},
          reads=lambda lay, it: [lay.datasets_dir(None, 0)], writes=lambda lay, it: [lay.novices_dir(None, 0)],
          params=("protocol.seeds", "novice"), shows="N_1 <- fit on D_BC"),
    Stage("critic", "ThriftyDAgger's risk critic Q_R for epoch i: N_i drives alone, then TD training on D_BC, "
          "the earlier rollouts and every novice-only episode so far", over=Over.EPOCH, needs=Need.CRITIC,
          reads=lambda lay, it: _unique(_critic_inputs(lay, it)),
          writes=lambda lay, it: [lay.critics_dir(it.method, it.epoch)],
          params=("protocol.seeds", "env", *START_SET_PARAMS, "methods.{method}"),
          shows="N_i alone; Q_R by TD backups -> critic"),
    Stage("rollout", "D_i, I_i: one epoch of the method's gated rollouts with N_i", over=Over.EPOCH,
          # P fitted to the expert (the human gate's), N_i where it drives, and what the method's gate
          # reads beyond them (its needs: _gate_inputs)
          reads=lambda lay, it: _unique([lay.permitted_dir,
                                         *([lay.novices_dir(*it.previous)] if get_method(it.method).novice_drives else []),
                                         *_gate_inputs(lay, it)]),
          writes=lambda lay, it: [lay.rollouts_dir(it.method, it.epoch)],
          params=ROLLOUT_PARAMS, shows="pi_i = gate ? expert : N_i -> D_i, I_i"),
    Stage("aggregate", "D <- D u D_i", over=Over.EPOCH,
          reads=lambda lay, it: [lay.datasets_dir(*it.previous), lay.rollouts_dir(it.method, it.epoch)],
          writes=lambda lay, it: [lay.datasets_dir(it.method, it.epoch)],
          params=("protocol.seeds",), shows="D <- D u D_i"),
    Stage("train", "N_{i+1} <- ensemble fit on D", over=Over.EPOCH,
          reads=lambda lay, it: [lay.datasets_dir(it.method, it.epoch)],
          writes=lambda lay, it: [lay.novices_dir(it.method, it.epoch)],
          params=("protocol.seeds", "novice"), shows="N_{i+1} <- fit on D"),
    Stage("threshold", "tau <- mean of the final 25 % of HG-DAgger's intervention log", fits_tau=True,
          reads=lambda lay, it: [lay.rollouts_dir(m, i) for m in _tau(it) for i in _epochs(it)],
          writes=lambda lay, it: [lay.threshold_dir],
          params=("protocol.seeds", "protocol.epochs"), shows="tau <- mean of the last 25 % of I"),
    Stage("evaluate", "learning curve over N_1..N_{K+1}, the final novice's test drives, the training rollouts' burden",
          over=Over.METHOD,
          reads=lambda lay, it: [*_trained(lay, it), *(lay.rollouts_dir(it.method, i) for i in _epochs(it)),
                                 *(lay.critics_dir(it.method, i) for i in _epochs(it)
                                   if Need.CRITIC in get_method(it.method).needs)],  # the critic's own drives
          writes=lambda lay, it: [lay.evaluation_dir(it.method)],
          params=("protocol.seeds", "env", "protocol.epochs", "eval"),
          shows="learning curve, test drives, burden"),
    Stage("risk", "tau's meaning: safety inside/outside P-hat, risk maps, classification against threshold",
          fits_tau=True, reads=lambda lay, it: [*(lay.novices_dir(m, it.epochs) for m in _tau(it)),
                                                lay.threshold_dir, lay.permitted_dir],
          writes=lambda lay, it: [lay.risk_root],
          params=("protocol.seeds", "env", "expert.gate", "protocol.epochs", "eval"),
          shows="Table I, risk maps, Fig. 8"),
    Stage("fallback", "the future work at test time: the final novice under a doubt-gated fallback (brake, expert)",
          over=Over.METHOD, fits_tau=True,
          reads=lambda lay, it: [lay.threshold_dir, lay.novices_dir(it.method, it.epochs)],
          writes=lambda lay, it: [lay.fallback_dir(it.method)], files=PERSON_PRESETS,  # the expert fallback's person
          params=("protocol.seeds", "env", "expert.driver", "protocol.epochs", "eval"),
          shows="final novice + doubt-gated fallback"),
    Stage("compare", "Bhattacharyya distance of each method's steering to the expert's, on matched drives",
          reads=lambda lay, it: [lay.evaluation_dir(m) for m in it.methods],
          writes=lambda lay, it: [lay.compare_root], files=PERSON_PRESETS,  # the `ideal` reference's person
          params=("protocol.seeds", "env", "expert", "eval"), shows="Bhattacharyya vs the expert"),
    Stage("report", "report.md, results.json and figures over seeds, beside the paper's numbers, with a verdict per claim",
          # params.yaml: the report carries the resolved config and its hash; study.json: its
          # "Where the claims hold" tables
          reads=lambda lay, it: [*(lay.evaluation_dir(m) for m in it.methods), lay.threshold_dir, lay.risk_root,
                                 lay.compare_root, *(lay.fallback_dir(m) for m in it.methods), lay.permitted_dir,
                                 lay.root / "study" / "study.json"],
          writes=lambda lay, it: [lay.report_dir], cached=False, files=("params.yaml",), headline=True,
          shows="over seeds: report.md, results.json"),
    Stage("track", "MLflow: one parent run for this reproduction, a run per method and seed with its curves",
          reads=lambda lay, it: [lay.report_dir, lay.root / "metrics"], files=("params.yaml",),
          # its record of the run it logged (not in git): a fresh clone has none, so `dvc repro` logs there too
          writes=lambda lay, it: [lay.tracking_record], cached=False, metrics=False,
          shows="everything above into MLflow"),
)


# -- expansion ------------------------------------------------------------------------------
def items(stage: Stage, methods: Sequence[str], epochs: int) -> list[Item]:
    methods = tuple(methods)
    if stage.over is Over.ONCE:
        return [Item(None, None, epochs, methods)]
    if stage.over is Over.METHOD:
        return [Item(m, None, epochs, methods) for m in methods]
    return [Item(m, i, epochs, methods) for m in methods for i in range(1, epochs + 1)]


def plan(methods: Sequence[str], epochs: int) -> list[tuple[Stage, Item]]:
    """Every (stage, item) of a run of `methods` over `epochs` epochs, in the order a job runs them:
    the table's order, with a run of consecutive per-epoch stages repeated per (method, epoch) (epoch i
    of a method is its rollout, aggregate and train) and the stages that read tau only where a method
    learns one."""
    learns_tau = any(get_method(m).fits_tau for m in methods)
    table = [s for s in TABLE if learns_tau or not s.fits_tau]
    out: list[tuple[Stage, Item]] = []
    k = 0
    while k < len(table):
        group = [table[k]]
        while table[k].over is Over.EPOCH and k + 1 < len(table) and table[k + 1].over is Over.EPOCH:
            k += 1
            group.append(table[k])
        for item in items(group[0], methods, epochs):
            steps = _in_epoch_order(group) if group[0].over is Over.EPOCH else group
            out += [(s, item) for s in steps if s.runs_for(item.method)]
        k += 1
    return out


def job_stages(methods: Sequence[str], epochs: int, *, skip: tuple[str, ...] = ("track",)) -> list[tuple[str, Callable, dict]]:
    """(stage id, run function, arguments) of a job in process, in plan order (a job logs to MLflow itself)."""
    return [(s.stage_id(it), _function(s), s.arguments(it)) for s, it in plan(methods, epochs) if s.name not in skip]


def epoch_stages(method: str, epoch: int, epochs: int) -> list[tuple[str, Callable, dict]]:
    """Epoch `epoch` of `method` in process: its rollout, aggregate and train stages."""
    item = Item(method, epoch, epochs, (method,))
    return [(s.stage_id(item), _function(s), s.arguments(item)) for s in _in_epoch_order(TABLE)
            if s.runs_for(method)]


def _in_epoch_order(stages: Sequence[Stage]) -> list[Stage]:
    """The per-epoch stages among `stages`, in the order of an epoch's steps (hgd.protocol.EPOCH_STEPS,
    the in-process loop's order too)."""
    return sorted((s for s in stages if s.over is Over.EPOCH), key=lambda s: EPOCH_STEPS.index(s.name))


def _function(stage: Stage) -> Callable:
    return importlib.import_module(stage.module).run


def made_by(kind: str, method: str | None = None, epoch: int | None = None) -> str:
    """The stage that writes an artifact of `kind` (a Layout folder: "datasets", "novices", "permitted", "rollouts", "critics",
    "threshold", "evaluation", "compare", "risk", "fallback") for `method` and `epoch`, with its command. It plans the
    DAG to find it: a reader takes `partial(made_by, ...)` and words it only for a missing or broken file's message."""
    probe = Layout(Path("outputs"))
    wanted = {"datasets": lambda: probe.datasets_dir(method, epoch), "novices": lambda: probe.novices_dir(method, epoch),
              "permitted": lambda: probe.permitted_dir,
              "rollouts": lambda: probe.rollouts_dir(method, epoch), "threshold": lambda: probe.threshold_dir,
              "critics": lambda: probe.critics_dir(method, epoch),
              "evaluation": lambda: probe.evaluation_dir(method), "compare": lambda: probe.compare_root,
              "risk": lambda: probe.risk_root, "fallback": lambda: probe.fallback_dir(method)}[kind]()
    methods = tuple(dict.fromkeys([m for m in (method, tau_method()) if m]))  # the stages that read tau need one
    for stage, item in plan(methods, max(epoch or 1, 1)):
        if wanted in stage.writes(probe, item):
            return f"{stage.stage_id(item)} ({stage.command(item)}; under DVC: dvc repro {stage.target(item)})"
    raise KeyError(f"no stage writes {wanted}")


def readme_table() -> str:
    """The README's stage table: each entry, what it makes and where."""
    item = Item("M", 1, 1, ("M",))
    rows = []
    for stage in TABLE:
        name = {Over.ONCE: stage.stage_id(Item(None, None, 1, ())), Over.METHOD: f"{stage.name}-M",
                Over.EPOCH: f"{stage.name}-M-i"}[stage.over]
        where = ", ".join(str(p).replace("epoch_1", "epoch_i") for p in stage.writes(OUTPUTS, item))
        rows.append(f"{name:<14}{stage.shows:<40}-> {where}")
    return "\n".join(rows)


if __name__ == "__main__":
    print(readme_table())
