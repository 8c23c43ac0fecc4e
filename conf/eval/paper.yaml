# The paper's evaluation (Section IV).
curve_layouts: 8
layout_seed: 20190520
final_layouts: 5
final_samples: 5000
starts: random  # random: test drives start in S (fixed per layout) | nominal: lane centre
start_check_s: 10.0  # a random start is kept only if the scripted expert recovers from it within this many s (0: every state of S)
stall_speed: 0.5
stall_time_s: 5.0
safety_samples: 100
safety_horizon_s: 20.0
safety_y_range: 2.25
safety_heading_deg: 15.0
safety_speed_min: 4.0
safety_speed_max: 5.0
safety_obstacle_distance: 8.0
tau_multiple: 1.0
safety_roads: 20
map_length: 40.0
map_behind: 5.0
map_resolution: 0.25
map_margin: 1.5
map_curvatures: 41
map_points_per_trajectory: 80
classification_layouts: 40
thresholds: 60
threshold_min: 0.01  # the threshold grid spans [threshold_min, threshold_max] * tau
threshold_max: 1000.0
map_unreached: mask  # mask | nearest
map_headings: gate  # gate (clipped to expert.gate.max_heading) | arc
steering_bins: 41
steering_range: 0.5
# the test-time fallback (stage fallback; the paper's future work): engages above multiple x tau,
# hands back below min(1, multiple) x tau after fallback_hold_s (the human gate's min_hold)
fallback_tau_multiple: 1.0  # the headline: the learned tau itself, the edge of the paper's P-hat
fallback_hold_s: 1.0
fallback_multiples: [0.33, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0]
