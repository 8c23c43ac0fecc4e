# The paper protocol (Algorithm 1) as a static DAG, every stage over every training seed of
# protocol.seeds (each stage's output is one folder with a file per seed). Parameters come
# from params.yaml, composed from conf/ by `python -m pipeline.params [overrides]`; `chain`
# there lists the per-epoch stages with their folders (pipeline.plan). A stage's code deps are
# its pipeline modules and the whole hgd library, which every stage imports (through
# pipeline.config); tests/test_pipeline.py checks that they cover what each stage's module imports
# at load time (an import inside a function is not seen by that check).
stages:
  seed:
    desc: "D_BC: the expert drives alone"
    cmd: python -m pipeline.seed
    deps: [pipeline/seed.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd]
    params: [protocol.seeds, env, expert, protocol.seed_labels, protocol.max_seed_steps]
    outs: [outputs/seed/datasets]
    metrics:
      - outputs/metrics/seed.json:
          cache: false

  train_initial:
    desc: "N_1 <- ensemble fit on D_BC (shared by every method)"
    cmd: python -m pipeline.train epoch=0
    deps: [pipeline/train.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, outputs/seed/datasets]
    params: [protocol.seeds, novice]
    outs: [outputs/seed/novices]
    metrics:
      - outputs/metrics/train-0.json:
          cache: false

  rollout:
    foreach: ${chain}
    do:
      desc: "D_i, I_i: one epoch of the method's gated rollouts with N_i"
      cmd: python -m pipeline.rollout method=${item.method} epoch=${item.epoch}
      # N_i and the D it was trained on (robot-gated gates read both; ThriftyDAgger also reads the
      # method's earlier rollouts, which N_i depends on through D)
      deps: [pipeline/rollout.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, "${item.novice_in}", "${item.dataset_in}"]
      params:
        - protocol.seeds
        - env
        - expert
        - protocol.epochs  # the linear beta schedule spans the epochs
        - protocol.labels_per_epoch
        - protocol.max_steps_per_epoch
        - protocol.starts  # random: S's settings below draw the starts
        - eval.safety_y_range
        - eval.safety_heading_deg
        - eval.safety_speed_min
        - eval.safety_speed_max
        - eval.safety_obstacle_distance
        - eval.start_check_s
        - eval.stall_speed
        - eval.stall_time_s
        - methods.${item.method}
      outs: ["${item.rollout}"]
      metrics:
        - outputs/metrics/rollout-${key}.json:
            cache: false

  aggregate:
    foreach: ${chain}
    do:
      desc: "D <- D u D_i"
      cmd: python -m pipeline.aggregate method=${item.method} epoch=${item.epoch}
      deps: [pipeline/aggregate.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, "${item.dataset_in}", "${item.rollout}"]
      params: [protocol.seeds]
      outs: ["${item.dataset}"]
      metrics:
        - outputs/metrics/aggregate-${key}.json:
            cache: false

  train:
    foreach: ${chain}
    do:
      desc: "N_{i+1} <- ensemble fit on D"
      cmd: python -m pipeline.train method=${item.method} epoch=${item.epoch}
      deps: [pipeline/train.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, "${item.dataset}"]
      params: [protocol.seeds, novice]
      outs: ["${item.novice}"]
      metrics:
        - outputs/metrics/train-${key}.json:
            cache: false

  threshold:
    desc: "tau <- mean of the final 25 % of HG-DAgger's intervention log"
    cmd: python -m pipeline.threshold
    deps: [pipeline/threshold.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, outputs/hgdagger]
    params: [protocol.seeds, protocol.epochs]
    outs: [outputs/threshold]
    metrics:
      - outputs/metrics/threshold.json:
          cache: false

  evaluate:
    foreach: ${protocol.methods}
    do:
      desc: "learning curve over N_1..N_{K+1}, the final novice's test drives, the training rollouts' burden"
      cmd: python -m pipeline.evaluate method=${item}
      deps: [pipeline/evaluate.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, outputs/seed, "outputs/${item}"]
      params: [protocol.seeds, env, protocol.epochs, eval]
      outs: ["outputs/eval/${item}"]
      metrics:
        - outputs/metrics/evaluate-${item}.json:
            cache: false

  risk:
    desc: "tau's meaning: safety inside/outside P-hat, risk maps, classification against threshold"
    cmd: python -m pipeline.risk
    deps: [pipeline/risk.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, outputs/hgdagger, outputs/threshold]
    params: [protocol.seeds, env, expert.gate, protocol.epochs, eval]
    outs: [outputs/risk]
    metrics:
      - outputs/metrics/risk.json:
          cache: false

  compare:
    desc: "Bhattacharyya distance of each method's steering to the expert's, on matched drives"
    cmd: python -m pipeline.compare
    deps: [pipeline/compare.py, pipeline/results.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, outputs/eval,
           conf/expert/human.yaml, conf/expert/ideal.yaml]  # the `ideal` reference's person (composed from conf/)
    params: [protocol.seeds, env, expert, eval]
    outs: [outputs/compare]
    metrics:
      - outputs/metrics/compare.json:
          cache: false

  fallback:
    foreach: ${protocol.methods}
    do:
      desc: "the future work at test time: the final novice under a doubt-gated fallback (brake, expert)"
      cmd: python -m pipeline.fallback method=${item}
      deps: [pipeline/fallback.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd, outputs/threshold, "outputs/${item}",
             conf/expert/human.yaml, conf/expert/ideal.yaml]  # the expert fallback's person (the `ideal` preset's)
      params: [protocol.seeds, env, expert.driver, protocol.epochs, eval]
      outs: ["outputs/fallback/${item}"]
      metrics:
        - outputs/metrics/fallback-${item}.json:
            cache: false

  report:
    desc: "report.md, results.json and figures over seeds, beside the paper's numbers, with a verdict per claim"
    cmd: python -m pipeline.report
    # params.yaml: the report carries the resolved config and its hash; study.json: its "Where the claims hold" tables
    deps: [pipeline/report.py, pipeline/results.py, pipeline/report_study.py, pipeline/report_beyond.py,
           pipeline/markdown.py, pipeline/common.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd,
           params.yaml, outputs/eval, outputs/threshold, outputs/risk, outputs/compare, outputs/fallback,
           outputs/study/study.json]
    outs:
      - outputs/report:
          cache: false
    metrics:
      - outputs/metrics/report.json:  # the headline: final figures per method, mean over seeds
          cache: false

  track:
    desc: "MLflow: one parent run for this reproduction, a run per method and seed with its curves"
    cmd: python -m pipeline.track
    deps: [pipeline/track.py, pipeline/tracking.py, pipeline/config.py, pipeline/artifacts.py, pipeline/plan.py, hgd,
           params.yaml, outputs/report, outputs/metrics]

# `dvc plots show` (HTML; offline it is blank: the PNG is outputs/report/learning_curves.png):
# the learning curves, mean over seeds, one colour per method of protocol.methods (a method left out
# of it leaves its file missing, which `dvc plots show` reports)
plots:
  - collisions per metre over training:
      x: labels
      y:
        outputs/report/curves/BC.json: collision_rate
        outputs/report/curves/DAgger.json: collision_rate
        outputs/report/curves/HG-DAgger.json: collision_rate
        outputs/report/curves/EnsembleDAgger.json: collision_rate
        outputs/report/curves/ThriftyDAgger.json: collision_rate
      x_label: expert labels
      y_label: collisions per metre (1/m)
  - road departures per metre over training:
      x: labels
      y:
        outputs/report/curves/BC.json: departure_rate
        outputs/report/curves/DAgger.json: departure_rate
        outputs/report/curves/HG-DAgger.json: departure_rate
        outputs/report/curves/EnsembleDAgger.json: departure_rate
        outputs/report/curves/ThriftyDAgger.json: departure_rate
      x_label: expert labels
      y_label: road departures per metre (1/m)
