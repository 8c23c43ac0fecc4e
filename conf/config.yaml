# hgd: the root config. Choose a group with `group=option`, set a key with `group.key=value`.
# Each section starts from its typed schema, hgd's dataclass defaults (pipeline.base.config,
# schema/*): the group files state only what differs from them.
defaults:
  - schema/env@env
  - schema/novice@novice
  - schema/method@method
  - schema/methods@methods
  - schema/protocol@protocol
  - schema/eval@eval
  - schema/tracking@tracking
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
    subdir: ${hydra.job.num}  # the job's overrides: its run name, .hydra/overrides.yaml and job_result.json
  # `python -m pipeline.sweep -m` alone: one job per method, each over protocol.seeds
  sweeper:
    params:
      method: bc,dagger,hgdagger
  callbacks:
    sweep_tracking:
      _target_: pipeline.sweep.SweepTracking
