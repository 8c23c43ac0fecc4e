"""The methods, one registry entry each: the one place a method's name is spelled.

A method is a gate (who is in control at each step, which steps are labelled) plus a few
facts the protocol and the report need. Adding a method is adding an entry here:

  name          how configs, artifacts and results name it ("hgdagger")
  display       how tables and figures name it ("HG-DAgger")
  gate          the factory GateContext -> the epoch's Gate
  fits_tau      its intervention log I yields the risk threshold tau (HG-DAgger)
  stream        its key in seed derivation (ensemble seeds); never reuse or renumber
  description   one line for the README's and the report's method tables
  style         its colour and marker in every figure
  needs         what else its gate reads (each a Need: an artifact of some epochs, e.g. HISTORY, this
                method's rollouts of epochs 1 .. i-1); the pipeline's DVC deps and loads, and the
                in-process loop's, follow from it (pipeline.stages.ARTIFACTS)
  novice_drives the novice N_i drives some steps (a rollout reads N_i)
  robot_keys    the RobotGateConfig fields its gate reads (the robot-gated methods)
  reads_schedule  its gate reads DAgger's beta schedule
  causes        what can make its expert take control (hgd.algorithms.gates.CAUSES), counted per cause
  refits        its gate refits its thresholds as it drives (ThriftyDAgger): the rollout stage and the
                training figures count the refits per epoch (hgd.algorithms.thrifty.threshold_refits)

A gate that follows the expert's own judgement of when to take over (HG-DAgger's) reads
GateContext.human: the simulated human's gate, or a real person's takeovers (hgd.protocol.person).

PAPER_METHODS are the paper's three (the claims compare them); ALL_METHODS adds the robot-gated
ones beyond the paper (ensembledagger, thriftydagger). Which methods a run compares is a setting
(hgd.protocol.ProtocolConfig.methods, by default ALL_METHODS).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, ClassVar

from hgd.algorithms.gates import CoinFlipGate, ExpertOnlyGate, Gate, HumanGatedGate
from hgd.algorithms.robot import EnsembleDAggerGate, RobotGateConfig
from hgd.algorithms.schedules import BetaSchedule
from hgd.algorithms.thrifty import ThriftyDAggerGate
from hgd.errors import ConfigError
from hgd.experts.gate import GateConfig
from hgd.world.config import WorldConfig

class Artifact(Enum):
    """What a stage makes and a gate may read, per (method, epoch): each is a folder of the pipeline's
    layout (pipeline.stages.ARTIFACTS) and a list in an in-process run (hgd.protocol.loop)."""

    NOVICE = "novice"  # N_{e+1}
    DATASET = "dataset"  # D after epoch e
    ROLLOUT = "rollout"  # D_e, I_e: every step of epoch e's rollouts
    CRITIC = "critic"  # the risk critic Q_R of epoch e


class Epochs(Enum):
    """Which epochs' artifacts a gate of epoch i reads (epoch 0: the shared D_BC and N_1)."""

    SEED = "seed"  # epoch 0: N_1, D_BC
    PREVIOUS = "previous"  # what epoch i reads: the method's epoch i-1 (for i = 1 the shared epoch 0)
    EARLIER = "earlier"  # the method's epochs 1 .. i-1, a tuple
    CURRENT = "current"  # the method's epoch i (its critic, made before the rollout)


@dataclass(frozen=True)
class Need:
    """One input a gate reads beyond the state: an artifact of some epochs, arriving in the
    GateContext's `inputs` under this Need. The pipeline's DVC deps and loads and the in-process
    loop's lookups all come from `owners`."""

    key: str  # its name in messages and in make_gate's inputs (a keyword)
    artifact: Artifact
    epochs: Epochs
    what: str  # for the message that refuses a context without it

    HISTORY: ClassVar[Need]
    FIRST_NOVICE: ClassVar[Need]
    SEED_DATA: ClassVar[Need]
    CRITIC: ClassVar[Need]

    def owners(self, method: str, epoch: int) -> list[tuple[str | None, int]]:
        """(method, epoch) of each artifact it reads in `method`'s epoch `epoch` (method None: shared)."""
        if self.epochs is Epochs.SEED:
            return [(None, 0)]
        if self.epochs is Epochs.PREVIOUS:
            return [(method if epoch > 1 else None, epoch - 1)]
        if self.epochs is Epochs.EARLIER:
            return [(method, j) for j in range(1, epoch)]
        return [(method, epoch)]

    def value(self, loaded: Sequence[Any]) -> Any:
        """What the gate sees, from the artifacts of `owners` in order: a tuple for EARLIER, else the one."""
        return tuple(loaded) if self.epochs is Epochs.EARLIER else loaded[0]

    def gather(self, method: str, epoch: int, load: Callable[[Artifact, str | None, int], Any]) -> Any:
        """Its value in `method`'s epoch `epoch`, each artifact from load(artifact, method, epoch)."""
        return self.value([load(self.artifact, m, e) for m, e in self.owners(method, epoch)])


# the inputs the registered gates read (a new method may define its own beside its entry)
Need.HISTORY = Need("history", Artifact.ROLLOUT, Epochs.EARLIER, "this method's rollouts of epochs 1 .. i-1")
Need.FIRST_NOVICE = Need("first_novice", Artifact.NOVICE, Epochs.SEED, "N_1")
Need.SEED_DATA = Need("seed_data", Artifact.DATASET, Epochs.SEED, "D_BC")
Need.CRITIC = Need("critic", Artifact.CRITIC, Epochs.CURRENT, "the epoch's risk critic Q_R")


@dataclass(frozen=True)
class GateContext:
    """Everything an epoch's gate may read: the world, the expert's gate settings, DAgger's beta
    schedule, the epoch, the robot-gated settings, the inputs its method needs (by Need), and
    `human`: the gate of the expert's own judgement of when to take over (the simulated human's
    HumanGatedGate, or a real person's own takeovers: whoever builds the context supplies it)."""

    world: WorldConfig
    gate: GateConfig
    schedule: BetaSchedule
    epoch: int
    robot: RobotGateConfig = RobotGateConfig()
    inputs: Mapping[Need, Any] = field(default_factory=dict)
    human: Callable[[], Gate] | None = None

    def __getitem__(self, need: Need) -> Any:
        return self.inputs[need]


GateFactory = Callable[[GateContext], Gate]


@dataclass(frozen=True)
class Style:
    """How figures draw a method (matplotlib colour and marker)."""

    colour: str
    marker: str


@dataclass(frozen=True)
class Method:
    name: str
    display: str
    gate: GateFactory
    fits_tau: bool
    stream: int
    description: str
    style: Style
    needs: frozenset[Need] = frozenset()
    novice_drives: bool = True  # the novice N_i drives some of the epoch's steps (so a rollout needs it)
    robot_keys: tuple[str, ...] = ()
    reads_schedule: bool = False
    causes: tuple[str, ...] = ()
    refits: bool = False

    def make_gate(self, context: GateContext) -> Gate:
        """The epoch's gate from `context`; refuses a context that lacks what the method needs."""
        for need in sorted(self.needs, key=lambda n: n.key):
            if context.inputs.get(need) is None:
                raise ConfigError(f"method {self.name!r} is robot-gated: its gate needs {need.what} ({need.key}=...)")
        return self.gate(context)


def _human(c: GateContext) -> Gate:
    return c.human() if c.human is not None else HumanGatedGate(c.world, c.gate)


def _ensemble(c: GateContext) -> Gate:
    return EnsembleDAggerGate.from_data(c[Need.FIRST_NOVICE], c[Need.SEED_DATA], c.robot)


def _thrifty(c: GateContext) -> Gate:
    return ThriftyDAggerGate.from_data(c[Need.FIRST_NOVICE], c[Need.SEED_DATA], c[Need.HISTORY], c[Need.CRITIC], c.robot)


THRIFTY_KEYS = ("alpha", "agreement_tolerance", "risk_takeover", "risk_handback", "refit_after", "gamma", "success_horizon",
                "critic_hidden", "critic_learning_rate", "critic_batch", "critic_steps", "critic_polyak",
                "critic_positive_fraction", "novice_episodes")

BC, DAGGER, HGDAGGER = "bc", "dagger", "hgdagger"  # the paper's three, which its claims compare

REGISTRY: dict[str, Method] = {
    m.name: m
    for m in (
        Method(BC, "BC", lambda c: ExpertOnlyGate(), False, 1,
               "behavioural cloning: the expert drives, every step is labelled", Style("teal", "^"),
               novice_drives=False),
        Method(DAGGER, "DAgger", lambda c: CoinFlipGate(c.schedule(c.epoch)), False, 2,
               "a coin with P(expert) = beta_i picks the executed action; every visited state is labelled",
               Style("olive", "o"), reads_schedule=True, causes=("coin",)),
        Method(HGDAGGER, "HG-DAgger", _human, True, 3,
               "the novice drives until the expert takes over; only the expert's recovery labels are kept",
               Style("blue", "s"), causes=("person",)),
        Method("ensembledagger", "EnsembleDAgger", _ensemble, False, 4,
               "robot-gated: the expert labels every visited state and drives while the novice's doubt or its "
               "disagreement with the expert exceeds tau_d / tau_c (each N_1's order statistic on held-out D_BC)",
               Style("darkorange", "v"), frozenset({Need.FIRST_NOVICE, Need.SEED_DATA}),
               robot_keys=("alpha", "tau_doubt", "tau_discrepancy", "tail_rows"), causes=("doubt", "discrepancy")),
        Method("thriftydagger", "ThriftyDAgger", _thrifty, False, 5,
               "robot-gated: the novice asks for help on novelty (doubt above a quantile refit after every "
               "175-step segment) or risk (a TD-learned Q_R); the expert drives (labelled) until their actions agree "
               "and Q_R is high",
               Style("crimson", "P"), frozenset({Need.HISTORY, Need.FIRST_NOVICE, Need.SEED_DATA, Need.CRITIC}),
               robot_keys=THRIFTY_KEYS, causes=("novelty", "risk"), refits=True),
    )
}

PAPER_METHODS: tuple[str, ...] = (BC, DAGGER, HGDAGGER)
ALL_METHODS: tuple[str, ...] = tuple(REGISTRY)


def method(name: str) -> Method:
    """The registry entry of `name`; an unknown name is refused, listing the known ones."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        beyond = [m for m in REGISTRY if m not in PAPER_METHODS]
        raise ConfigError(f"unknown method {name!r} (known: {', '.join(PAPER_METHODS)}) or, beyond the paper, "
                          f"{', '.join(beyond)}") from None


def tau_method(methods: Sequence[str] = ALL_METHODS) -> str | None:
    """The method of `methods` whose intervention log gives the risk threshold tau (the first that fits
    one: HG-DAgger), or None."""
    return next((m for m in methods if method(m).fits_tau), None)


def display_name(name: str) -> str:
    return method(name).display

