# Sweeps on a Ray cluster: pip install 'hgd[ray]', start or join a cluster, then
#   python -m pipeline.sweep -m hydra/launcher=ray tracking=server method=bc,dagger,hgdagger seed=1,2,3
defaults:
  - ray

ray:
  remote:
    num_cpus: 2
