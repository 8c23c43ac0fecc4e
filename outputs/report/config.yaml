seed: null
env:
  lane_width: 3.0
  road_length: 1000.0
  obstacle_length: 4.0
  obstacle_width: 1.5
  obstacle_spacing: 30.0
  obstacle_jitter: 5.0
  first_obstacle_x: 40.0
  end_clearance: 30.0
  ego_length: 4.0
  ego_width: 1.5
  front_axle: 1.25
  rear_axle: 1.4
  max_steering: 0.5
  max_speed: 10.0
  speed_gain: 2.0
  max_acceleration: 3.0
  max_deceleration: 6.0
  ego_start_x: 5.0
  initial_speed: 4.5
  sensor_range: 50.0
  policy_frequency: 10.0
  simulation_frequency: 20.0
  time_limit: 300.0
  terminate_on_collision: false
  terminate_on_departure: false
  offroad_limit: 5.0
  collision_separation: 1.0
expert:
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
    edge_margin: null
    edge_horizon: 1.0
    max_heading: null
    ttc: null
    lateral_margin: null
    return_ttc: 4.0
    return_edge_margin: 0.5
    return_heading: 0.1
    return_lane_offset: 0.4
    min_hold: 1.0
novice:
  members: 5
  hidden:
  - 32
  - 32
  activation: tanh
  bootstrap: true
  max_epochs: 500
  batch_size: 512
  learning_rate: 0.01
  weight_decay: 0.0
  validation_fraction: 0.1
  patience: 8
  seed: 0
method:
  name: hgdagger
methods:
  bc:
    name: bc
  dagger:
    name: dagger
    schedule:
      kind: exponential
      initial: 0.85
      decay: 0.85
      final: 0.15
      beta: 0.5
  hgdagger:
    name: hgdagger
  ensembledagger:
    name: ensembledagger
    robot:
      alpha: 0.01
      tau_doubt: null
      tau_discrepancy: null
  thriftydagger:
    name: thriftydagger
    robot:
      alpha: 0.01
      agreement_tolerance: null
      risk_takeover: 0.48
      risk_handback: 0.495
      refit_after: 25
      gamma: 0.9999
      success_horizon: 175
      critic_hidden:
      - 32
      - 32
      critic_learning_rate: 0.001
      critic_batch: 1000
      critic_steps: 625
      critic_polyak: 0.9
      critic_positive_fraction: 0.1
      novice_episodes: 10
protocol:
  seed_labels: 10000
  epochs: 5
  labels_per_epoch: 2000
  max_steps_per_epoch: 40000
  max_seed_steps: 200000
  seeds:
  - 1
  - 2
  - 3
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  - 10
  starts: nominal
  methods:
  - bc
  - dagger
  - hgdagger
  - ensembledagger
  - thriftydagger
eval:
  curve_starts: 40
  final_starts: 100
  drive_s: 30.0
  layout_seed: 20190520
  final_layouts: 5
  final_samples: 5000
  starts: random
  start_check_s: 10.0
  stall_speed: 0.5
  stall_time_s: 5.0
  safety_samples: 100
  safety_horizon_s: 20.0
  safety_y_range: null
  safety_heading_deg: 15.0
  safety_speed_min: 4.0
  safety_speed_max: 5.0
  safety_obstacle_distance: 8.0
  tau_multiple: 1.0
  safety_batch_size: 4096
  safety_max_batches: 500
  safety_roads: 20
  map_length: 40.0
  map_behind: 5.0
  map_resolution: 0.25
  map_margin: 1.5
  map_curvatures: 41
  map_points_per_trajectory: 80
  classification_layouts: 40
  thresholds_per_decade: 100
  threshold_min: 1.0e-06
  threshold_max: 10.0
  map_unreached: mask
  map_headings: gate
  steering_bins: 41
  steering_range: 0.5
  fallback_tau_multiple: 1.0
  fallback_hold_s: 1.0
  fallback_multiples:
  - 0.33
  - 0.5
  - 1.0
  - 2.0
  - 3.0
  - 5.0
  - 10.0
  equivalence_collision_rate: 0.5
  equivalence_departure_rate: 0.5
  equivalence_bhattacharyya: 0.04944586530264279
  equivalence_safety_collision_rate: 0.4597106066640117
  equivalence_safety_departure_rate: 0.474900760833609
  equivalence_safety_departure_duration_s: 0.2820855614973262
tracking:
  enabled: true
  uri: sqlite:///outputs/mlflow.db
  experiment: hgd
