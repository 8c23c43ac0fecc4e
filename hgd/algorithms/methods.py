"""The methods, one registry entry each: the one place a method's name is spelled.

A method is a gate (who is in control at each step, which steps are labelled) plus a few
facts the protocol and the report need. Adding a method is adding an entry here:

  name          how configs, artifacts and results name it ("hgdagger")
  display       how tables and figures name it ("HG-DAgger")
  gate          make_gate(world, gate_config, schedule, epoch) -> the epoch's Gate
  fits_tau      its intervention log I yields the risk threshold tau (HG-DAgger)
  stream        its key in seed derivation (ensemble seeds); never reuse or renumber
  needs         what else its gate reads (Need), from a GateContext: NOVICE (N_i), DATASET (D, what
                N_i was trained on), HISTORY (this method's rollouts of epochs 1 .. i-1), SEED (N_1 and
                D_BC: the rules on held-out demonstrations), CRITIC (the epoch's risk critic Q_R)
  context_gate  with needs: the factory GateContext -> Gate (then `gate` is not used)
  robot_keys    the RobotGateConfig fields its gate reads (the robot-gated methods)
  reads_schedule  its gate reads DAgger's beta schedule
  causes        what can make its expert take control (hgd.algorithms.gates.CAUSES), counted per cause
  refits        its gate refits its thresholds as it drives (ThriftyDAgger): the rollout stage and the
                training figures count the refits per epoch (hgd.algorithms.thrifty.threshold_refits)

PAPER_METHODS are the paper's three (the claims compare them); ALL_METHODS adds the robot-gated
ones beyond the paper (ensembledagger, thriftydagger). Which methods a run compares is a setting
(hgd.protocol.ProtocolConfig.methods, by default ALL_METHODS).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from hgd.algorithms.critic import RiskCritic
from hgd.algorithms.gates import CoinFlipGate, ExpertOnlyGate, Gate, HumanGatedGate
from hgd.algorithms.records import Records
from hgd.algorithms.robot import EnsembleDAggerGate, RobotGateConfig
from hgd.algorithms.rollout import Novice
from hgd.algorithms.schedules import BetaSchedule
from hgd.algorithms.thrifty import ThriftyDAggerGate
from hgd.errors import ConfigError
from hgd.experts.gate import GateConfig
from hgd.world.config import WorldConfig

GateFactory = Callable[[WorldConfig, GateConfig, BetaSchedule, int], Gate]


@dataclass(frozen=True)
class GateContext:
    """Everything an epoch's gate may read: the world, the human gate's settings, DAgger's beta
    schedule, the epoch, the robot-gated settings and, for the methods that need them, N_i, the
    dataset D it was trained on, this method's earlier rollouts, N_1 with D_BC and the risk critic."""

    world: WorldConfig
    gate: GateConfig
    schedule: BetaSchedule
    epoch: int
    robot: RobotGateConfig = RobotGateConfig()
    novice: Novice | None = None
    dataset: Records | None = None
    history: Sequence[Records] = ()
    first_novice: Any = None  # N_1 (an hgd.novice.Ensemble: its config names its held-out rows)
    seed_data: Records | None = None  # D_BC
    critic: RiskCritic | None = None


ContextFactory = Callable[[GateContext], Gate]


class Need(Enum):
    """What a robot-gated method's gate reads beyond the state (the GateContext field of that name)."""

    NOVICE = "novice"  # N_i
    DATASET = "dataset"  # D, what N_i was trained on
    HISTORY = "history"  # this method's rollouts of epochs 1 .. i-1
    SEED = "seed_data"  # N_1 and D_BC (first_novice, seed_data)
    CRITIC = "critic"  # the epoch's risk critic Q_R


@dataclass(frozen=True)
class Method:
    name: str
    display: str
    gate: GateFactory | None
    fits_tau: bool
    stream: int
    description: str
    needs: frozenset[Need] = frozenset()
    context_gate: ContextFactory | None = None
    novice_drives: bool = True  # the novice N_i drives some of the epoch's steps (so a rollout needs it)
    robot_keys: tuple[str, ...] = ()
    reads_schedule: bool = False
    causes: tuple[str, ...] = ()
    refits: bool = False

    def make_gate(self, context: GateContext) -> Gate:
        """The epoch's gate from `context`; refuses a context that lacks what the method needs."""
        wanted = ((Need.NOVICE, "the epoch's novice N_i"), (Need.DATASET, "the dataset D N_i was trained on"),
                  (Need.SEED, "N_1 and D_BC (first_novice=..., seed_data=...)"), (Need.CRITIC, "the epoch's risk critic"))
        for need, what in wanted:
            missing = getattr(context, need.value) is None or (need is Need.SEED and context.first_novice is None)
            if need in self.needs and missing:
                raise ConfigError(f"method {self.name!r} is robot-gated: its gate needs {what} ({need.value}=...)")
        if self.context_gate is not None:
            return self.context_gate(context)
        assert self.gate is not None, f"method {self.name!r} has no gate factory"
        return self.gate(context.world, context.gate, context.schedule, context.epoch)


def _ensemble(c: GateContext) -> Gate:
    assert c.seed_data is not None
    return EnsembleDAggerGate.from_data(c.first_novice, c.seed_data, c.robot)


def _thrifty(c: GateContext) -> Gate:
    assert c.seed_data is not None and c.critic is not None
    return ThriftyDAggerGate.from_data(c.first_novice, c.seed_data, c.history, c.critic, c.robot)


THRIFTY_KEYS = ("alpha", "agreement_tolerance", "risk_takeover", "risk_handback", "refit_after", "gamma", "success_horizon",
                "critic_hidden", "critic_learning_rate", "critic_batch", "critic_steps", "critic_polyak",
                "critic_positive_fraction", "novice_episodes")


REGISTRY: dict[str, Method] = {
    m.name: m
    for m in (
        Method("bc", "BC", lambda world, gate, schedule, epoch: ExpertOnlyGate(), False, 1,
               "behavioural cloning: the expert drives, every step is labelled", novice_drives=False),
        Method("dagger", "DAgger", lambda world, gate, schedule, epoch: CoinFlipGate(schedule(epoch)), False, 2,
               "a coin with P(expert) = beta_i picks the executed action; every visited state is labelled",
               reads_schedule=True, causes=("coin",)),
        Method("hgdagger", "HG-DAgger", lambda world, gate, schedule, epoch: HumanGatedGate(world, gate), True, 3,
               "the novice drives until the expert takes over; only the expert's recovery labels are kept",
               causes=("person",)),
        Method("ensembledagger", "EnsembleDAgger", None, False, 4,
               "robot-gated: the expert labels every visited state and drives while the novice's doubt or its "
               "disagreement with the expert exceeds tau_d / tau_c (each N_1's order statistic on held-out D_BC)",
               frozenset({Need.NOVICE, Need.SEED}), _ensemble,
               robot_keys=("alpha", "tau_doubt", "tau_discrepancy", "tail_rows"), causes=("doubt", "discrepancy")),
        Method("thriftydagger", "ThriftyDAgger", None, False, 5,
               "robot-gated: the novice asks for help on novelty (doubt above a quantile refit after every "
               "175-step segment) or risk (a TD-learned Q_R); the expert drives (labelled) until their actions agree "
               "and Q_R is high",
               frozenset({Need.NOVICE, Need.HISTORY, Need.SEED, Need.CRITIC}), _thrifty, robot_keys=THRIFTY_KEYS,
               causes=("novelty", "risk"), refits=True),
    )
}

PAPER_METHODS: tuple[str, ...] = ("bc", "dagger", "hgdagger")
ALL_METHODS: tuple[str, ...] = tuple(REGISTRY)


def method(name: str) -> Method:
    """The registry entry of `name`; an unknown name is refused, listing the known ones."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        beyond = [m for m in REGISTRY if m not in PAPER_METHODS]
        raise ConfigError(f"unknown method {name!r} (known: {', '.join(PAPER_METHODS)}) or, beyond the paper, "
                          f"{', '.join(beyond)}") from None


def display_name(name: str) -> str:
    return method(name).display

