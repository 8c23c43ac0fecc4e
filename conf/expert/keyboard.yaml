# A real person at the keyboard as the expert (hgd/person/):
# a window opens and waits for them. Under hgdagger they take over by steering (past the
# dead band) or with the takeover key and hand back with the hand-back key; under bc they
# drive throughout; under dagger a coin picks whose command is executed each step.
# Key names are pygame's ('left', 'a', 'space', 'return', 'left shift', ...); Esc quits.
# (human/driver/gate, the simulated expert's, keep their defaults and are not used.)
# Its device settings (input: hgd.person.config.KeyboardConfig) and session (SessionConfig) keep
# hgd's defaults, each explained there; set a key here only where it differs.
defaults:
  - /schema/expert_keyboard@_here_
  - _self_
kind: keyboard
