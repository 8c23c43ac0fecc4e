# Sweeps on a Ray cluster: pip install 'hgd[ray]' (scripts/setup.sh does), start or join a cluster, then
#   python -m pipeline.sweep -m hydra/launcher=ray_cluster hydra.launcher.ray.init.address=HEAD:6379 \
#       tracking=server method=bc,dagger,hgdagger
# (no address: the launcher starts a Ray of its own on this machine; tests/test_launchers.py joins one on 127.0.0.1)
# (named apart from the plugin's own `ray` config, which it extends: the same name made Hydra recurse)
defaults:
  - ray

ray:
  init:
    # the plugin sets an object store size unless one is given, and Ray >= 2.x refuses any size when
    # joining a running cluster (init.address); null lets Ray choose when it starts one itself
    object_store_memory: null
    # jobs on the cluster's workers do not inherit the launching shell's environment: pass the sweep's
    # MLflow parent run (set by pipeline.sweep.SweepTracking before the jobs launch) explicitly
    runtime_env:
      env_vars:
        HGD_MLFLOW_PARENT_RUN: ${oc.env:HGD_MLFLOW_PARENT_RUN,""}
  remote:
    num_cpus: 2
