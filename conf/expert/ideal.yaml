# The simulated expert, preset 'ideal': the `human` preset's driver (pi_H) and gate, with
# none of a person's imperfections (no reaction delay, noise, wheel lag, over-correction
# or lane-change timing spread). Only what differs from human.yaml.
defaults:
  - human
  - _self_
preset: ideal
human:
  reaction_delay: 0.0
  steering_noise: 0.0
  wheel_time_constant: 0.0
  overcorrection: 0.0
  lane_change_spread: 0.0
