# The full condition study: 2^5 = 32 conditions x ten training seeds x every method, plus the
# four R5 conditions (DAgger alone). Sized for a cluster, e.g.
#   python -m pipeline.study spec=conf/study/full.yaml engine=ray engine.address=HEAD:6379 \
#       engine.cpus=10 tracking=server
# (engine.cpus: a unit's ten seeds run over that many processes). A condition is the main job's
# work (`dvc repro`, ten seeds x five methods: about 14 min on a 2-core machine), so the 36 take
# some 8-9 hours on one such machine: the committed study is conf/study/default.yaml.
#
# How its five factors are chosen. The half design (default.yaml) has five factors; the full
# design keeps the four that bear on where the claims hold -- where the drives start, which expert,
# where the training rollouts start, how dense the obstacles are -- and replaces the permitted set's
# heading limit by the lane width. The heading limit compared a superseded gate setting (0.35 rad,
# before the envelope-respecting 0.40 rad default); in the half design it changed HG-DAgger's labels
# gathered and no claim, so the full design holds it at today's default. The lane width is a
# property of the world the paper fixed (3 m) whose effect it did not measure; the wider level is a
# European motorway lane (3.7 m; env.lane_width, hgd.world.config.WorldConfig).
seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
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
  lane_width:    # the paper's 3 m lanes or a wider 3.7 m lane (the road is two lanes wide)
    paper: []
    wide: [env.lane_width=3.7]
design: full     # every combination: 32 conditions
# R5 (DAgger's late-epoch instability): DAgger alone under other beta schedules, both experts
extra:
  - {name: r5-dagger-human-linear, methods: [dagger], overrides: [expert=human, schedule=linear]}
  - {name: r5-dagger-human-constant, methods: [dagger], overrides: [expert=human, schedule=constant]}
  - {name: r5-dagger-ideal-linear, methods: [dagger], overrides: [expert=ideal, schedule=linear]}
  - {name: r5-dagger-ideal-constant, methods: [dagger], overrides: [expert=ideal, schedule=constant]}
