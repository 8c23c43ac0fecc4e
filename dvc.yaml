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
        - hgd/novice
        - hgd/protocol.py
        - ${item.novice_in}
      params:
        - seed
        - env
        - expert
        - protocol.epochs  # the linear beta schedule spans the epochs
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
        - pipeline/config.py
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
      - pipeline/config.py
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

  evaluate:
    foreach: [bc, dagger, hgdagger]
    do:
      desc: "learning curve over N_1..N_{K+1} and the final novice's test drives"
      cmd: python -m pipeline.evaluate method=${item}
      deps:
        - pipeline/evaluate.py
        - pipeline/common.py
        - pipeline/config.py
        - pipeline/artifacts.py
        - hgd/world
        - hgd/evaluation
        - hgd/novice
        - outputs/seed
        - outputs/${item}
      params:
        - env
        - protocol.epochs
        - eval.curve_layouts
        - eval.final_layouts
        - eval.final_samples
        - eval.layout_seed
      outs:
        - outputs/eval/${item}/final.json:
            cache: false
        - outputs/eval/${item}/drives.npz
      plots:
        - outputs/eval/${item}/curve.json:
            cache: false
            x: labels
            y: departure_rate
      metrics:
        - outputs/metrics/evaluate-${item}.json:
            cache: false

  risk:
    desc: "tau's meaning: safety inside/outside P-hat, risk maps, classification against threshold"
    cmd: python -m pipeline.risk
    deps:
      - pipeline/risk.py
      - pipeline/common.py
      - pipeline/config.py
      - pipeline/artifacts.py
      - hgd/world
      - hgd/evaluation
      - hgd/novice
      - outputs/hgdagger
      - outputs/threshold/tau.json
    params:
      - env
      - protocol.epochs
      - eval.layout_seed
      - eval.tau_multiple
      - eval.safety_samples
      - eval.safety_horizon_s
      - eval.safety_y_range
      - eval.safety_heading_deg
      - eval.safety_speed_min
      - eval.safety_speed_max
      - eval.safety_obstacle_distance
      - eval.safety_batch_size
      - eval.safety_max_batches
      - eval.safety_roads
      - eval.map_length
      - eval.map_behind
      - eval.map_resolution
      - eval.map_margin
      - eval.map_curvatures
      - eval.map_points_per_trajectory
      - eval.classification_layouts
      - eval.thresholds
    outs:
      - outputs/eval/risk
    metrics:
      - outputs/metrics/risk.json:
          cache: false

  compare:
    desc: "Bhattacharyya distance of each method's steering to the expert's"
    cmd: python -m pipeline.compare
    deps:
      - pipeline/compare.py
      - pipeline/common.py
      - pipeline/config.py
      - pipeline/artifacts.py
      - hgd/evaluation
      - hgd/experts
      - hgd/world
      - hgd/protocol.py
      - outputs/eval/bc/drives.npz
      - outputs/eval/dagger/drives.npz
      - outputs/eval/hgdagger/drives.npz
    params:
      - env
      - expert
      - eval.final_layouts
      - eval.final_samples
      - eval.layout_seed
      - eval.steering_bins
      - eval.steering_range
    outs:
      - outputs/eval/compare.json:
          cache: false
      - outputs/eval/expert_drives.npz
    metrics:
      - outputs/metrics/compare.json:
          cache: false

  report:
    desc: "report.md, results.json and figures beside the paper's numbers"
    cmd: python -m pipeline.report
    deps:
      - pipeline/report.py
      - pipeline/common.py
      - pipeline/config.py
      - pipeline/artifacts.py
      - hgd/evaluation
      - hgd/algorithms/records.py
      - outputs/eval
      - outputs/threshold/tau.json
      - outputs/bc
      - outputs/dagger
      - outputs/hgdagger
    params:
      - seed
      - protocol.epochs
      - eval.layout_seed
    outs:
      - outputs/report
    metrics:
      - outputs/metrics/report.json:
          cache: false

plots:
  - learning curve, road departures per metre:
      x: labels
      y:
        outputs/eval/bc/curve.json: departure_rate
        outputs/eval/dagger/curve.json: departure_rate
        outputs/eval/hgdagger/curve.json: departure_rate
  - learning curve, collisions per metre:
      x: labels
      y:
        outputs/eval/bc/curve.json: collision_rate
        outputs/eval/dagger/curve.json: collision_rate
        outputs/eval/hgdagger/curve.json: collision_rate
