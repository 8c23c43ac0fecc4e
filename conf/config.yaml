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


# The robot-gated methods' settings (ensembledagger, thriftydagger: in the main job through
# protocol.methods; params.yaml files each key under the method that reads it): why each default
# is what it is: hgd.algorithms.gates.RobotGateConfig.
robot:
  tau_doubt: 0.01  # EnsembleDAgger's doubt threshold (the committed five-seed run's mean learned tau, 0.0147, rounded)
  tau_discrepancy: 0.05  # EnsembleDAgger's action-discrepancy threshold (0.2 m drift in 1 s at 4.5 m/s)
  alpha: 0.01  # ThriftyDAgger's target intervention rate (Hoque et al.'s default)
  risk_horizon_s: 2.5  # ThriftyDAgger's risk horizon (the human gate's ttc)
  agreement_tolerance: null  # ThriftyDAgger's hand-back agreement; null: refit each epoch on D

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
