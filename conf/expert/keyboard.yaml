# A real person at the keyboard as the expert (hgd/person/):
# a window opens and waits for them. Under hgdagger they take over by steering (past the
# dead band) or with the takeover key and hand back with the hand-back key; under bc they
# drive throughout; under dagger a coin picks whose command is executed each step.
# Key names are pygame's ('left', 'a', 'space', 'return', 'left shift', ...); Esc quits.
# (human/driver/gate, the simulated expert's, keep their defaults and are not used.)
kind: keyboard
input:
  steer_left: left
  steer_right: right
  faster: up
  slower: down
  takeover: t
  handback: space
  start: return
  steering_range: 0.4  # rad at full lock
  steer_rate: 1.0  # rad/s while a steering key is held
  center_rate: 2.0  # rad/s back to straight when released
  dead_band: 0.1  # fraction of steering_range beyond which steering is a takeover
  cruise_speed: 4.5  # m/s at the start of each rollout
  speed_range: [0.0, 8.0]
  speed_rate: 2.0  # m/s per s while a speed key is held
session:
  realtime: true  # pace at env.policy_frequency
  wait_for_start: true  # prompt before each rollout
  stop_speed: 0.1
  stop_timeout: 15.0
  doubt_range: [1.0e-06, 1.0]  # the doubt bar's ends (log scale)
  threshold: null  # tau on the doubt bar; null: from the threshold stage's file (root's, else outputs/threshold/seed_<s>.json)
  show_threshold: true  # false: no tau on the doubt bar
