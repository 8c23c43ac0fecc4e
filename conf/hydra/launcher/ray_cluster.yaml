# Sweeps on a Ray cluster: pip install 'hgd[ray]', start or join a cluster, then
#   python -m pipeline.sweep -m hydra/launcher=ray_cluster tracking=server method=bc,dagger,hgdagger
# (named apart from the plugin's own `ray` config, which it extends: the same name made Hydra recurse)
defaults:
  - ray

ray:
  remote:
    num_cpus: 2
