# A tiny evaluation for tests: only what differs from the paper's (paper.yaml).
defaults:
  - paper
  - _self_
curve_starts: 2
final_starts: 4
final_layouts: 2
final_samples: 300
safety_samples: 4
safety_horizon_s: 3.0
safety_roads: 2
map_length: 20.0
map_resolution: 0.5
map_curvatures: 11
map_points_per_trajectory: 20
classification_layouts: 2
thresholds_per_decade: 2
