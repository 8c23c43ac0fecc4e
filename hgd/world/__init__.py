"""The driving world: config, obstacle layouts, geometry and the gymnasium env."""

from hgd.world.config import LANES, WorldConfig
from hgd.world.env import EgoState, WeaveEnv
from hgd.world.geometry import ACT_DIM, ACT_NAMES, OBS_DIM, OBS_NAMES, STATE_NAMES, observe
from hgd.world.layout import Layout, Obstacle, random_layout

__all__ = [
    "ACT_DIM", "ACT_NAMES", "LANES", "OBS_DIM", "OBS_NAMES", "STATE_NAMES",
    "EgoState", "Layout", "Obstacle", "WeaveEnv", "WorldConfig", "observe", "random_layout",
]
