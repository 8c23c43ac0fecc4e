"""The expert side: pi_H, the simulated human around it, and its gate; or a real person
(hgd.experts.person: their input device, their commands, their gate)."""

from hgd.experts.gate import GateConfig, HumanGate, PermittedSet
from hgd.experts.human import HUMAN_PRESETS, HumanConfig, SimulatedHuman, human_preset
from hgd.experts.scripted import ExpertConfig, ScriptedExpert

# hgd.experts.person builds on hgd.algorithms.gates, which imports this package: load it on first use
_PERSON = ("Command", "FailSafeGate", "JoystickConfig", "JoystickInput", "KeyboardConfig", "KeyboardInput",
           "PersonExpert", "PersonGate", "make_person_gate")


def __getattr__(name: str):
    if name in _PERSON:
        from hgd.experts import person

        return getattr(person, name)
    raise AttributeError(f"module 'hgd.experts' has no attribute {name!r}")


__all__ = [
    "HUMAN_PRESETS", "Command", "ExpertConfig", "FailSafeGate", "GateConfig", "HumanConfig", "HumanGate",
    "JoystickConfig", "JoystickInput", "KeyboardConfig", "KeyboardInput", "PermittedSet", "PersonExpert",
    "PersonGate", "ScriptedExpert", "SimulatedHuman", "human_preset", "make_person_gate",
]
