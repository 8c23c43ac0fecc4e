"""A protocol step with a real person as the expert: their real-time session around the one rollout loop.

collect_with_person() opens the session window (hgd.person.window.Session), reads the
person's device (hgd.person.devices) every step, and runs hgd.algorithms.rollout.collect
with two hooks:

- on_step (Session.on_step), before each action is executed: draw, pace, read the input;
  Esc, closing the window or a lost device end the session (the completed rollouts kept);
- on_rollout_end, after each completed rollout: the window puts how it ended into words
  (Session.rollout_ended, shown before the next rollout), then the caller's callback (e.g. to
  write the completed rollouts so far, atomically, so that a crash loses only the one in progress).

When the collection is over, the window shows how the session ended and waits for a key
(Session.finish). progress(labels, steps) is called before every step.

The records are exactly those of a simulated expert's collection (hgd.algorithms.records):
the person's command is expert_action, labelled/takeover come from the method's gate: the
registry's (make_gate, with the inputs its needs name), the person's own takeovers (PersonGate) as
the human gate HG-DAgger's reads, wrapped in FailSafeGate.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hgd.algorithms.gates import PersonGate
from hgd.algorithms.methods import Need
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice, collect
from hgd.errors import ConfigError
from hgd.person.config import SessionConfig
from hgd.person.devices import InputDevice, make_input
from hgd.person.expert import FailSafeGate, PersonExpert
from hgd.person.window import Session
from hgd.protocol.config import ExpertSetup, MethodSetup
from hgd.protocol.steps import make_gate
from hgd.world.config import WorldConfig
from hgd.world.env import WeaveEnv

log = logging.getLogger(__name__)


@dataclass
class SessionOutcome:
    records: Records  # every completed rollout, in the simulated expert's format
    reason: str  # "done" (the label/step budget), "quit" or why the device was lost
    rollouts: int  # completed rollouts
    late_steps: int  # steps that took longer than 1/policy_frequency
    endings: list[str]  # how each completed rollout ended, in words (hgd.person.window.describe_end)

    @property
    def complete(self) -> bool:
        return self.reason == "done"


def collect_with_person(
    world: WorldConfig,
    setup: ExpertSetup,
    method: MethodSetup,
    novice: Novice | None,
    epoch: int,
    *,
    labels: int,
    max_steps: int,
    seed: int,
    session: SessionConfig | None = None,
    on_rollout_end: Callable[[Records], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    device: InputDevice | None = None,
    inputs: Mapping[Need, Any] | None = None,
) -> SessionOutcome:
    """A person's collection for `method`, its gate the registry's (BC: they drive throughout;
    DAgger: a coin with P(person) = beta_epoch picks the executed action; HG-DAgger: they take over
    and hand back; a robot-gated method: its gate, reading `inputs` as its needs name, hands them
    control). Same roads, records and budgets as hgd.protocol.rollout_epoch; epoch 0 with BC is the
    seed data D_BC. `device` replaces the one setup.input names (tests)."""
    if not setup.is_person and device is None:
        raise ConfigError("collect_with_person needs a person's device: an ExpertSetup of kind keyboard or "
                          "joystick, or an InputDevice as `device`")
    config = session or SessionConfig()
    if device is None:
        device = make_input(setup.input)  # type: ignore[arg-type]
    expert = PersonExpert(device, world.dt)
    beta = method.schedule(epoch) if get_method(method.name).reads_schedule else None
    gate = FailSafeGate(make_gate(world, setup, method, epoch, inputs, human=lambda: PersonGate(expert)), expert)
    env = WeaveEnv(world=world, render_mode="rgb_array")
    view = Session(expert, config, method=method.name, beta=beta, labels=labels, epoch=epoch, progress=progress)
    completed = 0

    def rollout_done(records: Records) -> None:
        nonlocal completed
        completed += 1
        end = view.rollout_ended(records)
        log.info("rollout %d complete (%s): %d steps, %d labels, %d takeovers", completed, end, len(records),
                 records.n_labels, int(records.takeover.sum()))
        if on_rollout_end is not None:
            on_rollout_end(records)

    try:
        view.open(env)
        records = collect(env, expert, gate, novice if gate.needs_novice else None, labels=labels,
                          max_steps=max_steps, seed=seed, epoch=epoch, progress=progress,
                          on_step=view.on_step, on_rollout_end=rollout_done)
        view.finish()
    finally:
        view.close()
        env.close()
    return SessionOutcome(records, view.ended or "done", completed, view.late_steps, view.endings)
