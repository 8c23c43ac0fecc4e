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
      tail_rows: 50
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
      critic_batch: 50
      critic_steps: 12500
      critic_polyak: 0.995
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
  layout_seed: 20190520
  starts: random
  curve_starts: 40
  drive_s: 30.0
  tau_multiple: 1.0
  final:
    starts: 100
    layouts: 5
    samples: 5000
  start_set:
    y_range: null
    heading_deg: 15.0
    speed_min: 4.0
    speed_max: 5.0
    obstacle_distance: 8.0
    check_s: 10.0
    stall_speed: 0.5
    stall_time_s: 5.0
  safety:
    samples: 100
    horizon_s: 20.0
    batch_size: 4096
    max_batches: 500
    roads: 20
  map:
    length: 40.0
    behind: 5.0
    resolution: 0.25
    margin: 1.5
    curvatures: 41
    points_per_trajectory: 80
    unreached: mask
    headings: gate
  classification:
    layouts: 40
    thresholds_per_decade: 100
    threshold_min: 1.0e-06
    threshold_max: 10.0
  steering:
    bins: 41
    range: 0.5
  fallback:
    tau_multiple: 1.0
    hold_s: 1.0
    multiples:
    - 0.33
    - 0.5
    - 1.0
    - 2.0
    - 3.0
    - 5.0
    - 10.0
  margins:
    collision_rate: 0.5
    departure_rate: 0.5
    bhattacharyya: 0.04944586530264279
    safety_collision_rate: 0.4597106066640117
    safety_departure_rate: 0.474900760833609
    safety_departure_duration_s: 0.2820855614973262
tracking:
  enabled: true
  uri: sqlite:///outputs/mlflow.db
  experiment: hgd
