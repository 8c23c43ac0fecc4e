"""A method is a gate: who is in control at each step, and which steps are labelled.

- bc:       the expert is always in control; every step is labelled.
- dagger:   a coin with P(expert) = beta_i picks the executed action each step; every
            visited state gets the expert's label.
- hgdagger: the novice drives until the human gate fires (the state leaves the expert's
            permitted set); the expert keeps control until it hands back; only steps under
            expert control are labelled; each takeover moment is flagged so the novice's
            doubt there goes to the intervention log I.

Beyond the paper, two robot-gated methods (the novice itself asks for help):
- ensembledagger: hgd.algorithms.robot.EnsembleDAggerGate, the expert acts while the novice's doubt
            or its disagreement with the expert is too large (Menda et al. 2019);
- thriftydagger: hgd.algorithms.thrifty.ThriftyDAggerGate, the novice asks for help on novelty or
            learned risk and the expert hands back on agreement and low risk (Hoque et al. 2021).
A gate that reads the step's observation, doubt and actions defines observe(obs, novice_action,
doubt, expert_action); collect calls it before decide. Gates without it never see them.

One person model under every gate: the simulated person watches every step (collect asks for their
command at each), and is told whether their command was executed exactly where it is recorded as
their label (Decision.attending). Only there does their authority, and with it the over-correction
of hgd.experts.human, move: under DAgger's coin and EnsembleDAgger's gate (both label every visited
state, executed or not) and nowhere else, since every other gate labels only the steps the person
drives.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from hgd.errors import ConfigError
from hgd.experts.gate import GateConfig, HumanGate
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

# What made the expert take control (Records.cause holds a bit mask over these, bit i for CAUSES[i]):
# person: the person's own judgement (HG-DAgger's human gate, a real person's takeover); coin: DAgger's
# coin gave the expert a step the novice had before; novelty, risk: ThriftyDAgger's tests; doubt,
# discrepancy: EnsembleDAgger's (both where both failed). Never reorder: the bits are stored.
CAUSES: tuple[str, ...] = ("person", "coin", "novelty", "risk", "doubt", "discrepancy")


def cause_bit(name: str) -> int:
    """The bit of cause `name` in Records.cause."""
    return 1 << CAUSES.index(name)


class Decision(NamedTuple):
    expert_in_control: bool  # execute the expert's action
    labelled: bool  # keep (observation, expert label) in D_i
    takeover: bool  # the expert is taking control at this step (they did not have it at the step before)
    attending: bool  # the expert's command is recorded as their label: they learn whether it was executed
    cause: int = 0  # at a takeover, the bit mask of what made it (cause_bit); 0 elsewhere
    safety: float = math.nan  # the gate's learned Q_R(o, pi_N(o)) at this step (ThriftyDAgger), else NaN


PERSON, COIN = cause_bit("person"), cause_bit("coin")

# the two decisions most gates make: the expert drives and is labelled; the novice drives alone
EXPERT_DRIVES = Decision(expert_in_control=True, labelled=True, takeover=False, attending=True)
NOVICE_DRIVES = Decision(expert_in_control=False, labelled=False, takeover=False, attending=False)


class Gate(Protocol):
    """Who is in control at each step. Optional: needs_expert (False: collect may run without an
    expert) and observe(obs, novice_action, doubt, expert_action), which collect calls before
    decide for a gate that reads them (the robot-gated gates, the test-time fallback)."""

    needs_novice: bool

    def reset(self, seed: int) -> None: ...

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision: ...


class ExpertOnlyGate:
    """Behavioural cloning: the expert drives, every step is a label."""

    needs_novice = False

    def reset(self, seed: int) -> None:
        pass

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return EXPERT_DRIVES


class NoviceOnlyGate:
    """Evaluation: the novice drives alone; nothing is labelled, the expert never takes over
    and is not attending (collect may then run without an expert)."""

    needs_novice = True
    needs_expert = False

    def reset(self, seed: int) -> None:
        pass

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return NOVICE_DRIVES


class CoinFlipGate:
    """DAgger with mixing probability beta (for one epoch). A step the coin gives the expert after a
    step of the novice's (or a rollout's first) is a takeover, cause coin."""

    needs_novice = True

    def __init__(self, beta: float) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ConfigError(f"beta must lie in [0, 1], got {beta}")
        self.beta = beta
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.in_control = False

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        expert = bool(self.rng.random() < self.beta)
        takeover = expert and not self.in_control
        self.in_control = expert
        return Decision(expert_in_control=expert, labelled=True, takeover=takeover, attending=True,
                        cause=COIN if takeover else 0)


class HumanGatedGate:
    """HG-DAgger: the expert's own judgement of safety gates control (see hgd.experts.gate)."""

    needs_novice = True

    def __init__(self, world: WorldConfig, config: GateConfig | None = None) -> None:
        self.human_gate = HumanGate(world, config)

    def reset(self, seed: int) -> None:
        self.human_gate.reset()

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        in_control, taking_over = self.human_gate.update(state, layout)
        return Decision(expert_in_control=in_control, labelled=in_control, takeover=taking_over, attending=in_control,
                        cause=PERSON if taking_over else 0)


class PersonIntent(Protocol):
    takeover: bool  # the person means to take control (wheel past its dead band, the takeover key)
    handback: bool  # the hand-back key/button was pressed since the last read


class Attending(Protocol):
    """What PersonGate reads of the expert: its latest command (hgd.person.expert.PersonExpert)."""

    @property
    def command(self) -> PersonIntent: ...


class PersonGate:
    """HG-DAgger with a real person (hgd.person): the novice drives until the person's takeover
    intent begins (wheel out of its dead band, or the takeover key/button); the person then
    drives, every step labelled, until they press hand back. A takeover needs the intent to
    begin anew: handing back with the wheel still turned does not retake control at once.

    Reads the command PersonExpert.act read this step (collect calls act before decide).
    """

    needs_novice = True

    def __init__(self, expert: Attending) -> None:
        self.expert = expert
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._intent = False

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        command = self.expert.command
        takeover = not self.in_control and command.takeover and not self._intent
        self._intent = command.takeover
        if takeover:
            self.in_control = True
        elif self.in_control and command.handback:
            self.in_control = False
        return Decision(expert_in_control=self.in_control, labelled=self.in_control, takeover=takeover,
                        attending=self.in_control, cause=PERSON if takeover else 0)
