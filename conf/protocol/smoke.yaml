# A tiny protocol for tests: seconds, not minutes. Only what differs from the paper's.
defaults:
  - paper
  - _self_
seed_labels: 300
epochs: 2
labels_per_epoch: 100
max_steps_per_epoch: 600
max_seed_steps: 2000
seeds: [1, 2]
# the paper's three: a smoke `dvc repro` of 31 stages in about a minute (57-65 s on 2 cores, two
# thirds of it the stages' start-up and DVC's own work: benchmarks/bench_pipeline.py --floor; the
# robot-gated two run with protocol.methods=[...] or as a sweep, method=ensembledagger|thriftydagger)
methods: [bc, dagger, hgdagger]
