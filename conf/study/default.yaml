# The condition study (python -m pipeline.study): where do the paper's claims hold?
# Each condition is the main job's configuration (conf/config.yaml) with its overrides,
# run for every method over `seeds`, and judged with the same claims as the report.
# The committed study: the half design at the seeds that fit one 2-core machine; the full
# 2^5 design at ten seeds is conf/study/full.yaml (for a cluster: README, the condition study).
seeds: [1, 2, 3]
methods: [bc, dagger, hgdagger, ensembledagger, thriftydagger]
base: []  # overrides every condition shares
# Factors, each with two levels (name: overrides); the first level listed is the "-" level.
factors:
  eval_starts:   # where the learning-curve and test drives start
    nominal: [eval.starts=nominal]
    random: [eval.starts=random]
  expert:        # the simulated expert's imperfections
    human: [expert=human]
    ideal: [expert=ideal]
  train_starts:  # where the training rollouts start (HG-DAgger's and DAgger's epochs; D_BC and BC stay nominal)
    nominal: [protocol.starts=nominal]
    random: [protocol.starts=random]
  spacing:       # obstacle spacing: the paper's 30 +- 5 m or denser
    paper: []
    dense: [env.obstacle_spacing=22.0]
  lane:          # lane width: the paper's 3 m or wider (3.5 m: the cars of the two lanes leave a 2 m gap, wider
    paper: []    # than the car, along the lane line). Was the permitted set's heading limit (0.35 / 0.40 rad):
    wide: [env.lane_width=3.5]  # P is now fitted to the expert in every condition (stage permitted), and an
    # explicit 0.35 rad, leaving 0.44 % of the expert's own steps outside P, is refused
# full: every combination (32); half: the 2^(5-1) fraction whose last factor's level is the
# parity of the others' (resolution V: no main effect or two-factor interaction is aliased
# with another main effect or two-factor interaction), 16 conditions.
design: half
# R5 (DAgger's late-epoch instability): DAgger alone under other beta schedules, both experts
extra:
  # the main job's own condition (its defaults: random test starts, the human expert, nominal training
  # starts, the paper's spacing and lanes) and its ideal-expert twin, all five methods: where the study
  # and the main job overlap, their per-seed figures must be identical (the report shows both)
  - {name: main, overrides: []}
  - {name: main-ideal, overrides: [expert=ideal]}
  - {name: r5-dagger-human-linear, methods: [dagger], overrides: [expert=human, schedule=linear]}
  - {name: r5-dagger-human-constant, methods: [dagger], overrides: [expert=human, schedule=constant]}
  - {name: r5-dagger-ideal-linear, methods: [dagger], overrides: [expert=ideal, schedule=linear]}
  - {name: r5-dagger-ideal-constant, methods: [dagger], overrides: [expert=ideal, schedule=constant]}
