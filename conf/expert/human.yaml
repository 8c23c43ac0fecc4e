# The simulated expert, preset 'human': pi_H (driver), the person around it (human)
# and the person's judgement of safety (gate). See hgd/experts/.
kind: simulated
preset: human
human:
  reaction_delay: 0.2
  steering_noise: 0.01
  wheel_time_constant: 0.15
  overcorrection: 1.0
  authority_window: 1.0
  lane_change_spread: 20.0
driver:
  nominal_speed: 4.5
  lookahead_time: 1.5
  lookahead_min: 6.0
  plan_distance: 45.0
  clear_margin: 1.0
  max_steering: 0.4
  brake_gain: 0.8
  standoff: 1.5
  lateral_margin: 0.3
gate:
  edge_margin: 0.2
  edge_horizon: 1.0
  max_heading: 0.40  # holds the expert's own lane changes: it reaches 0.364 rad (tests/test_experts.py)
  ttc: 2.5
  lateral_margin: 0.2
  return_ttc: 4.0
  return_edge_margin: 0.5
  return_heading: 0.1
  return_lane_offset: 0.4
  min_hold: 1.0
