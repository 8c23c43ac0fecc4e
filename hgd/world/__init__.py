"""The driving world: config, obstacle layouts, geometry, the observation and the simulator.

The gymnasium env `hgd/Weave-v0` around the simulator is hgd.world.env.WeaveEnv (it
imports highway-env, so it is not imported here).
"""

from hgd.world.config import LANES, WorldConfig
from hgd.world.geometry import ACT_DIM, ACT_NAMES, OBS_DIM, OBS_NAMES, STATE_NAMES
from hgd.world.layout import Layout, Obstacle, random_layout
from hgd.world.observation import observe
from hgd.world.sim import EgoState, WeaveSim

__all__ = [
    "ACT_DIM", "ACT_NAMES", "LANES", "OBS_DIM", "OBS_NAMES", "STATE_NAMES",
    "EgoState", "Layout", "Obstacle", "WeaveSim", "WorldConfig", "observe", "random_layout",
]
