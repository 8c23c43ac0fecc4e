# A real person with a joystick, gamepad or steering wheel and pedals as the expert
# (hgd/person/), read through pygame's joystick API.
# Under hgdagger they take over by turning the wheel past the dead band (or with the
# takeover button) and hand back with the hand-back button -- the paper's protocol; under
# bc they drive throughout; under dagger a coin picks whose command is executed each step.
# Find your device's axis and button indices with any joystick tester (e.g. `jstest`).
# Unplugging it mid-session slows the car to a stop and ends the session, keeping every
# completed rollout. (human/driver/gate, the simulated expert's, are not used.)
# Its device settings (input: hgd.person.config.JoystickConfig) and session (SessionConfig) keep
# hgd's defaults, each explained there; set a key here only where it differs.
defaults:
  - /schema/expert_joystick@_here_
  - _self_
kind: joystick
