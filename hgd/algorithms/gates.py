"""A method is a gate: who is in control at each step, and which steps are labelled.

- bc:       the expert is always in control; every step is labelled.
- dagger:   a coin with P(expert) = beta_i picks the executed action each step; every
            visited state gets the expert's label.
- hgdagger: the novice drives until the human gate fires (the state leaves the expert's
            permitted set); the expert keeps control until it hands back; only steps under
            expert control are labelled; each takeover moment is flagged so the novice's
            doubt there goes to the intervention log I.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from hgd.errors import ConfigError
from hgd.experts.gate import GateConfig, HumanGate
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

METHODS = ("bc", "dagger", "hgdagger")


class Decision(NamedTuple):
    expert_in_control: bool  # execute the expert's action
    labelled: bool  # keep (observation, expert label) in D_i
    takeover: bool  # the expert is taking control at this step (HG-DAgger)
    attending: bool  # the expert is producing commands (it learns whether they were executed)


class Gate(Protocol):
    needs_novice: bool

    def reset(self, seed: int) -> None: ...

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision: ...


class ExpertOnlyGate:
    """Behavioural cloning: the expert drives, every step is a label."""

    needs_novice = False

    def reset(self, seed: int) -> None:
        pass

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return Decision(True, True, False, True)


class NoviceOnlyGate:
    """Evaluation: the novice drives alone; nothing is labelled, the expert never takes over
    and is not attending (collect may then run without an expert)."""

    needs_novice = True
    needs_expert = False

    def reset(self, seed: int) -> None:
        pass

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return Decision(False, False, False, False)


class CoinFlipGate:
    """DAgger with mixing probability beta (for one epoch)."""

    needs_novice = True

    def __init__(self, beta: float) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ConfigError(f"beta must lie in [0, 1], got {beta}")
        self.beta = beta
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return Decision(bool(self.rng.random() < self.beta), True, False, True)


class HumanGatedGate:
    """HG-DAgger: the expert's own judgement of safety gates control (see hgd.experts.gate)."""

    needs_novice = True

    def __init__(self, world: WorldConfig, config: GateConfig | None = None) -> None:
        self.human_gate = HumanGate(world, config)

    def reset(self, seed: int) -> None:
        self.human_gate.reset()

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        in_control, taking_over = self.human_gate.update(state, layout)
        return Decision(in_control, in_control, taking_over, in_control)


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
        return Decision(self.in_control, self.in_control, takeover, self.in_control)
