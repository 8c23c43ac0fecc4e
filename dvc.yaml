# The paper protocol (Algorithm 1) as a static DAG. Parameters come from params.yaml,
# composed from conf/ by `python -m pipeline.params [overrides]`; `chain` there lists the
# per-epoch stages with their paths (epoch i reads N_i and D after epoch i-1).
stages:
  seed:
    desc: "D_BC: the expert drives alone"
    cmd: python -m pipeline.seed
    deps:
      - pipeline/seed.py
      - pipeline/common.py
      - pipeline/config.py
      - pipeline/artifacts.py
      - hgd/world
      - hgd/experts
      - hgd/algorithms
      - hgd/protocol.py
    params:
      - seed
      - env
      - expert
      - protocol.seed_labels
      - protocol.max_seed_steps
    outs:
      - outputs/seed/dataset.npz
    metrics:
      - outputs/metrics/seed.json:
          cache: false

  train_initial:
    desc: "N_1 <- ensemble fit on D_BC (shared by every method)"
    cmd: python -m pipeline.train epoch=0
    deps:
      - pipeline/train.py
      - pipeline/common.py
      - pipeline/config.py
      - pipeline/artifacts.py
      - hgd/novice
      - hgd/algorithms/records.py
      - hgd/protocol.py
      - outputs/seed/dataset.npz
    params:
      - seed
      - novice
    outs:
      - outputs/seed/novice.safetensors
    metrics:
      - outputs/metrics/train-0.json:
          cache: false

  rollout:
    foreach: ${chain}
    do:
      desc: "D_i, I_i: one epoch of the method's gated rollouts with N_i"
      cmd: python -m pipeline.rollout method=${item.method} epoch=${item.epoch}
      deps:
        - pipeline/rollout.py
        - pipeline/common.py
        - pipeline/config.py
        - pipeline/artifacts.py
        - hgd/world
        - hgd/experts
        - hgd/algorithms
        - hgd/protocol.py
        - ${item.novice_in}
      params:
        - seed
        - env
        - expert
        - protocol.labels_per_epoch
        - protocol.max_steps_per_epoch
        - methods.${item.method}
      outs:
        - ${item.rollout}
      metrics:
        - outputs/metrics/rollout-${key}.json:
            cache: false

  aggregate:
    foreach: ${chain}
    do:
      desc: "D <- D u D_i"
      cmd: python -m pipeline.aggregate method=${item.method} epoch=${item.epoch}
      deps:
        - pipeline/aggregate.py
        - pipeline/common.py
        - pipeline/artifacts.py
        - hgd/algorithms/records.py
        - ${item.dataset_in}
        - ${item.rollout}
      outs:
        - ${item.dataset}
      metrics:
        - outputs/metrics/aggregate-${key}.json:
            cache: false

  train:
    foreach: ${chain}
    do:
      desc: "N_{i+1} <- ensemble fit on D"
      cmd: python -m pipeline.train method=${item.method} epoch=${item.epoch}
      deps:
        - pipeline/train.py
        - pipeline/common.py
        - pipeline/config.py
        - pipeline/artifacts.py
        - hgd/novice
        - hgd/algorithms/records.py
        - hgd/protocol.py
        - ${item.dataset}
      params:
        - seed
        - novice
      outs:
        - ${item.novice}
      metrics:
        - outputs/metrics/train-${key}.json:
            cache: false

  threshold:
    desc: "tau <- mean of the final 25 % of HG-DAgger's intervention log"
    cmd: python -m pipeline.threshold
    deps:
      - pipeline/threshold.py
      - pipeline/common.py
      - pipeline/artifacts.py
      - hgd/algorithms
      - outputs/hgdagger
    params:
      - protocol.epochs
    outs:
      - outputs/threshold/tau.json:
          cache: false
    metrics:
      - outputs/metrics/threshold.json:
          cache: false
