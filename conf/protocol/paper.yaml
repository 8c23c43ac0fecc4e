# The paper's protocol (Algorithm 1, Sec. IV): |D_BC| = 10,000, K = 5 epochs of 2,000 labels.
seed_labels: 10000
epochs: 5
labels_per_epoch: 2000
max_steps_per_epoch: 40000  # the paper's footnote: an epoch may end before its labels when the novice rarely needs help
max_seed_steps: 200000
seeds: [1, 2, 3, 4, 5]  # training seeds: every claim is decided over these
starts: nominal  # training rollouts (DAgger, HG-DAgger) start at a lane centre, as in the paper | random: in S
# the methods compared (the DVC DAG): the paper's three, then the robot-gated two beyond it
methods: [bc, dagger, hgdagger, ensembledagger, thriftydagger]
