"""The driving world: config, obstacle layouts, geometry, the observation and the simulator
(one episode: WeaveSim; many stepped together: BatchSim).

The gymnasium env `hgd/Weave-v0` around the simulator is hgd.world.env.WeaveEnv (it
imports highway-env, so it is not imported here).
"""

from hgd.world.batch import BatchSim
from hgd.world.config import LANES, WorldConfig
from hgd.world.geometry import ACT_DIM, ACT_NAMES, OBS_DIM, OBS_NAMES, STATE_NAMES
from hgd.world.layout import Layout, Obstacle, random_layout
from hgd.world.observation import observe
from hgd.world.sim import EgoState, Snapshot, WeaveSim

__all__ = [
    "ACT_DIM", "ACT_NAMES", "LANES", "OBS_DIM", "OBS_NAMES", "STATE_NAMES",
    "BatchSim", "EgoState", "Layout", "Obstacle", "Snapshot", "WeaveSim", "WorldConfig", "observe", "random_layout",
]
