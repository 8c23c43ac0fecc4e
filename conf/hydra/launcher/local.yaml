# Sweeps on this machine: joblib, one job per core (training uses one torch thread per job).
defaults:
  - joblib

n_jobs: 2
