# A tiny protocol for tests: seconds, not minutes.
seed_labels: 300
epochs: 2
labels_per_epoch: 100
max_steps_per_epoch: 600
max_seed_steps: 2000
