# The paper's protocol: |D_BC| = 10,000, K = 5 epochs of 2,000 labels.
seed_labels: 10000
epochs: 5
labels_per_epoch: 2000
max_steps_per_epoch: 40000
max_seed_steps: 200000
