"""The person as the Expert of the rollout loop, and the gates of a person's session.

PersonExpert reads the person's device once per step (hgd.person.devices); HG-DAgger's
gate for a person is hgd.algorithms.gates.PersonGate (the person's own takeovers, handed to the
method's gate factory as GateContext.human by hgd.protocol.person); FailSafeGate wraps any method's
gate and gives the car to the person's "slow to a stop" command once their device is lost.
"""

from __future__ import annotations

from hgd.algorithms.gates import Decision, Gate
from hgd.person.devices import Command, InputDevice
from hgd.world.layout import Layout


class PersonExpert:
    """The Expert protocol over a person's input device.

    act() reads the device once per step and returns the person's command, whether or
    not it will be executed (under HG-DAgger the person watches the novice and steers
    only to take over). `command` is the last read, for the gate and the overlay.
    """

    def __init__(self, device: InputDevice, dt: float) -> None:
        self.device = device
        self.dt = dt
        self.executed = False
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.device.reset()
        self.command = Command(0.0, getattr(self.device.config, "cruise_speed", 0.0), False, False)

    def act(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[float, float]:
        self.command = self.device.read(self.dt)
        return self.command.steering, self.command.speed

    def feedback(self, executed: bool) -> None:
        self.executed = executed

    @property
    def stopping(self) -> bool:
        """The device is lost: the person's command is now 'slow to a stop'."""
        return self.device.lost is not None


class FailSafeGate:
    """Any method's gate, until the person's device is lost: from then on the person's
    command (slow to a stop) is executed, unlabelled, whatever the method would do."""

    def __init__(self, inner: Gate, expert: PersonExpert) -> None:
        self.inner = inner
        self.expert = expert
        self.needs_novice = inner.needs_novice
        if hasattr(inner, "observe"):  # a robot-gated gate is shown each step's doubt and actions first
            self.observe = inner.observe

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        decision = self.inner.decide(state, layout)
        if self.expert.stopping:
            return Decision(expert_in_control=True, labelled=False, takeover=False, attending=True)
        return decision
