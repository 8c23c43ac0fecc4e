# The novice: an MLP ensemble; its doubt is the L2 norm of the members' output variances.
members: 5
hidden:
- 32
- 32
activation: tanh
bootstrap: true
max_epochs: 60
batch_size: 512
learning_rate: 0.003
weight_decay: 0.0
validation_fraction: 0.1
patience: 8
seed: 0
