# A tiny evaluation for tests: only what differs from the paper's (paper.yaml).
defaults:
  - paper
  - _self_
curve_starts: 2
final:
  starts: 4
  layouts: 2
  samples: 300
safety:
  samples: 4
  horizon_s: 3.0
  roads: 2
map:
  length: 20.0
  resolution: 0.5
  curvatures: 11
  points_per_trajectory: 20
classification:
  layouts: 2
  thresholds_per_decade: 2
