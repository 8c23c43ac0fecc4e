"""Geometry of the world: the bicycle model, box overlap, the state/observation/action names.

The observation itself, which reads the obstacle layout, is hgd.world.observation.observe.
"""

from __future__ import annotations

import math

from hgd.world.config import WorldConfig

OBS_DIM = 7
OBS_NAMES = ("y", "theta", "speed", "l_left", "l_right", "d_left", "d_right")
ACT_DIM = 2
ACT_NAMES = ("steering", "speed_command")
STATE_NAMES = ("x", "y", "theta", "speed")


def bicycle_step(
    x: float, y: float, theta: float, speed: float, steering: float, acceleration: float, dt: float, config: WorldConfig
) -> tuple[float, float, float, float]:
    """One Euler step of the kinematic bicycle model about the centre of mass.

    beta, the slip angle of the centre of mass, follows from the axle distances:
    beta = atan(l_r tan(delta) / (l_f + l_r)).
    """
    beta = math.atan(config.rear_axle * math.tan(steering) / config.wheelbase)
    x += speed * math.cos(theta + beta) * dt
    y += speed * math.sin(theta + beta) * dt
    theta += speed * math.sin(beta) / config.rear_axle * dt
    speed = max(0.0, speed + acceleration * dt)
    return x, y, theta, speed


def ego_box_overlaps(x: float, y: float, theta: float, ox: float, oy: float, config: WorldConfig) -> bool:
    """Separating-axis test: the ego's rotated box against an axis-aligned obstacle box."""
    c, s = abs(math.cos(theta)), abs(math.sin(theta))
    hl, hw = config.ego_length / 2, config.ego_width / 2
    ohl, ohw = config.obstacle_length / 2, config.obstacle_width / 2
    dx, dy = ox - x, oy - y
    if abs(dx) >= c * hl + s * hw + ohl or abs(dy) >= s * hl + c * hw + ohw:
        return False
    ct, st = math.cos(theta), math.sin(theta)
    if abs(dx * ct + dy * st) >= hl + c * ohl + s * ohw:
        return False
    return abs(-dx * st + dy * ct) < hw + s * ohl + c * ohw
