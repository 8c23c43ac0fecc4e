# hgd: the root config. Choose a group with `group=option`, set a key with `group.key=value`.
defaults:
  - env: default
  - expert: human
  - novice: default
  - method: hgdagger
  - schedule: exponential
  - protocol: paper
  - eval: paper
  - tracking: local
  - override hydra/launcher: local
  - _self_


# Hydra's own run folders live apart from DVC's outputs (outputs/seed, outputs/<method>, ...).
hydra:
  run:
    dir: outputs/hydra/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/hydra/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  # `python -m pipeline.sweep -m` alone: one job per method, each over protocol.seeds
  sweeper:
    params:
      method: bc,dagger,hgdagger
  callbacks:
    sweep_tracking:
      _target_: pipeline.sweep.SweepTracking
