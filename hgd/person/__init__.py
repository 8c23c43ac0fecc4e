"""A real person as the expert (the paper's vehicle experiment): keyboard, joystick or wheel.

  config    KeyboardConfig, JoystickConfig (the device's mapping), SessionConfig (the window)
  devices   KeyboardInput, JoystickInput: pygame's input, once per step, as a Command
  expert    PersonExpert (the rollout loop's Expert over a device), FailSafeGate
  window    Session: the session window, its overlay, pacing and quit handling

A person's collection (collect_with_person) is a protocol step: hgd.protocol.person. HG-DAgger's
gate for a person is hgd.algorithms.gates.PersonGate. Only the settings are imported here: devices,
expert and window import pygame (and the window highway-env's viewer), so they are imported from
their modules and a pipeline stage that reads the settings loads neither.
"""

from hgd.person.config import (
    PERSON_KINDS,
    JoystickConfig,
    KeyboardConfig,
    SessionConfig,
    default_input,
)

__all__ = ["PERSON_KINDS", "JoystickConfig", "KeyboardConfig", "SessionConfig", "default_input"]
