"""hgd: HG-DAgger, behavioural cloning and DAgger on the paper's weaving task.

Importing hgd registers the gymnasium id `hgd/Weave-v0`.
"""

import gymnasium as gym

ENV_ID = "hgd/Weave-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="hgd.world.env:WeaveEnv")

__all__ = ["ENV_ID"]
