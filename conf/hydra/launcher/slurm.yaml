# Sweeps on a SLURM cluster through submitit: pip install 'hgd[slurm]', then
#   python -m pipeline.sweep -m hydra/launcher=slurm tracking=server method=bc,dagger,hgdagger 
defaults:
  - submitit_slurm

timeout_min: 60
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
