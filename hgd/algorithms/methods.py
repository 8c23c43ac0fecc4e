"""The methods, one registry entry each: the one place a method's name is spelled.

A method is a gate (who is in control at each step, which steps are labelled) plus a few
facts the protocol and the report need. Adding a method is adding an entry here:

  name          how configs, artifacts and results name it ("hgdagger")
  display       how tables and figures name it ("HG-DAgger")
  gate          make_gate(world, gate_config, schedule, epoch) -> the epoch's Gate
  fits_tau      its intervention log I yields the risk threshold tau (HG-DAgger)
  stream        its key in seed derivation (ensemble seeds); never reuse or renumber
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hgd.algorithms.gates import CoinFlipGate, ExpertOnlyGate, Gate, HumanGatedGate
from hgd.algorithms.schedules import BetaSchedule
from hgd.errors import ConfigError
from hgd.experts.gate import GateConfig
from hgd.world.config import WorldConfig

GateFactory = Callable[[WorldConfig, GateConfig, BetaSchedule, int], Gate]


@dataclass(frozen=True)
class Method:
    name: str
    display: str
    gate: GateFactory
    fits_tau: bool
    stream: int
    description: str


REGISTRY: dict[str, Method] = {
    m.name: m
    for m in (
        Method("bc", "BC", lambda world, gate, schedule, epoch: ExpertOnlyGate(), False, 1,
               "behavioural cloning: the expert drives, every step is labelled"),
        Method("dagger", "DAgger", lambda world, gate, schedule, epoch: CoinFlipGate(schedule(epoch)), False, 2,
               "a coin with P(expert) = beta_i picks the executed action; every visited state is labelled"),
        Method("hgdagger", "HG-DAgger", lambda world, gate, schedule, epoch: HumanGatedGate(world, gate), True, 3,
               "the novice drives until the expert takes over; only the expert's recovery labels are kept"),
    )
}

METHOD_NAMES: tuple[str, ...] = tuple(REGISTRY)


def method(name: str) -> Method:
    """The registry entry of `name`; an unknown name is refused, listing the known ones."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown method {name!r} (known: {', '.join(REGISTRY)})") from None


def display_name(name: str) -> str:
    return method(name).display
