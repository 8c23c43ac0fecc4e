"""A real person as the expert (the paper's vehicle experiment): keyboard, joystick or wheel.

  config    KeyboardConfig, JoystickConfig (the device's mapping), SessionConfig (the window)
  devices   KeyboardInput, JoystickInput: pygame's input, once per step, as a Command
  expert    PersonExpert (the rollout loop's Expert over a device), FailSafeGate, make_person_gate
  window    Session: the session window, its overlay, pacing and quit handling
  session   collect_with_person: a person's collection around hgd.algorithms.rollout.collect

HG-DAgger's gate for a person is hgd.algorithms.gates.PersonGate. The window and the
session (which import highway-env for its viewer) are imported from their modules.
"""

from hgd.person.config import PERSON_KINDS, JoystickConfig, KeyboardConfig, SessionConfig, default_input
from hgd.person.devices import Command, InputDevice, InputLost, JoystickInput, KeyboardInput, make_input
from hgd.person.expert import FailSafeGate, PersonExpert, make_person_gate

__all__ = [
    "PERSON_KINDS", "Command", "FailSafeGate", "InputDevice", "InputLost", "JoystickConfig", "JoystickInput",
    "KeyboardConfig", "KeyboardInput", "PersonExpert", "SessionConfig", "default_input", "make_input",
    "make_person_gate",
]
