# A small study for trying the engines (python -m pipeline.study spec=conf/study/smoke.yaml
# engine=local|ray): two conditions of the smoke protocol, every method, two training seeds;
# about a minute on this machine.
seeds: [1, 2]
methods: [bc, dagger, hgdagger, ensembledagger, thriftydagger]
base: [protocol=smoke, eval=smoke]
factors:
  eval_starts:
    nominal: [eval.starts=nominal]
    random: [eval.starts=random]
design: full
