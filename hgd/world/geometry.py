"""Geometry of the world: the bicycle model, box overlap, the state/observation/action names.

The observation itself, which reads the obstacle layout, is hgd.world.observation.observe.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hgd.world.config import WorldConfig

OBS_DIM = 7
OBS_NAMES = ("y", "theta", "speed", "l_left", "l_right", "d_left", "d_right")
ACT_DIM = 2
ACT_NAMES = ("steering", "speed_command")
STATE_NAMES = ("x", "y", "theta", "speed")


def slip_angle(steering: float, config: WorldConfig) -> float:
    """beta, the slip angle of the centre of mass: atan(l_r tan(delta) / (l_f + l_r)). With math's
    tan and atan always (numpy's vectorised float64 tan and arctan may differ in the last bit)."""
    return math.atan(config.rear_axle * math.tan(steering) / config.wheelbase)


def slip_angles(steering: np.ndarray, config: WorldConfig) -> np.ndarray:
    """`slip_angle` of each steering angle (math's tan and atan, one element at a time)."""
    rear, wheelbase, tan, atan = config.rear_axle, config.wheelbase, math.tan, math.atan
    return np.array([atan(rear * tan(delta) / wheelbase) for delta in steering.tolist()])


def bicycle_motion(x: Any, y: Any, theta: Any, speed: Any, beta: Any, dt: float, rear_axle: float, trig: Any = math
                   ) -> tuple[Any, Any, Any]:
    """(x, y, theta) after one Euler step of the kinematic bicycle model at slip angle beta: floats
    with trig=math, or numpy arrays with trig=numpy (whose float64 sin and cos give math's values
    bit for bit, checked by tests/test_batch.py), term for term the same arithmetic."""
    x = x + speed * trig.cos(theta + beta) * dt
    y = y + speed * trig.sin(theta + beta) * dt
    theta = theta + speed * trig.sin(beta) / rear_axle * dt
    return x, y, theta


def bicycle_step(
    x: float, y: float, theta: float, speed: float, steering: float, acceleration: float, dt: float, config: WorldConfig
) -> tuple[float, float, float, float]:
    """One Euler step of the kinematic bicycle model about the centre of mass (`bicycle_motion` at
    the `slip_angle` of the steering), the speed changed by acceleration * dt and kept >= 0."""
    x, y, theta = bicycle_motion(x, y, theta, speed, slip_angle(steering, config), dt, config.rear_axle)
    return x, y, theta, max(0.0, speed + acceleration * dt)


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


def ego_boxes_overlap(x: np.ndarray, y: np.ndarray, theta: np.ndarray, ox: np.ndarray, oy: np.ndarray,
                      config: WorldConfig) -> np.ndarray:
    """`ego_box_overlaps` for arrays of (ego, obstacle) pairs, term for term the same arithmetic
    (for finite inputs the same answer: tests/test_batch.py); the rotated axes are tested only
    for the pairs whose bounding boxes overlap, as the scalar test returns early."""
    c, s = np.abs(np.cos(theta)), np.abs(np.sin(theta))
    hl, hw = config.ego_length / 2, config.ego_width / 2
    ohl, ohw = config.obstacle_length / 2, config.obstacle_width / 2
    dx, dy = ox - x, oy - y
    out = (np.abs(dx) < c * hl + s * hw + ohl) & (np.abs(dy) < s * hl + c * hw + ohw)
    k = np.flatnonzero(out)
    if k.size:
        c, s, dx, dy, theta = c[k], s[k], dx[k], dy[k], theta[k]
        ct, st = np.cos(theta), np.sin(theta)
        out[k] = (np.abs(dx * ct + dy * st) < hl + c * ohl + s * ohw) & (np.abs(-dx * st + dy * ct) < hw + s * ohl + c * ohw)
    return out
