"""The expert side: pi_H, the simulated human around it, and its gate. (A real person as the
expert is hgd.person.)"""

from hgd.experts.gate import GateConfig, HumanGate, PermittedSet
from hgd.experts.human import HUMAN_PRESETS, HumanConfig, SimulatedHuman, human_preset
from hgd.experts.scripted import ExpertConfig, ScriptedExpert

__all__ = [
    "HUMAN_PRESETS", "ExpertConfig", "GateConfig", "HumanConfig", "HumanGate", "PermittedSet", "ScriptedExpert",
    "SimulatedHuman", "human_preset",
]
