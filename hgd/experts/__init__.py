"""The expert side: pi_H, the simulated human around it, and its gate. (A real person as the
expert is hgd.person.)"""

from hgd.experts.gate import GateConfig, HumanGate, PermittedSet
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ExpertConfig, ScriptedExpert

__all__ = [
    "ExpertConfig", "GateConfig", "HumanConfig", "HumanGate", "PermittedSet", "ScriptedExpert", "SimulatedHuman",
]
