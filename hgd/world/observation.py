"""The novice's observation o = O(x): the paper's seven features, from the geometry."""

from __future__ import annotations

import numpy as np

from hgd.world.geometry import OBS_DIM
from hgd.world.layout import Layout


def observe(states: np.ndarray, layout: Layout) -> np.ndarray:
    """The novice's observation o = O(x) for states (B, 4) of (x, y, theta, speed) -> (B, 7) float32.

    Features (paper Sec. III-A), all from the geometry:
      y        lateral offset of the centre of mass from the median (m, + left)
      theta    heading relative to the road (rad, + left)
      speed    m/s
      l_left   distance from the centre to the left edge of the current lane (m)
      l_right  distance from the centre to the right edge of the current lane (m)
               The current lane is the one the centre is over (left lane for y >= 0); off
               the road the nearest lane is used, so one of l_left, l_right is negative.
      d_left   gap from the ego's front bumper to the rear bumper of the leading obstacle
      d_right  in the left / right lane (m). "Leading" means not yet cleared: the obstacle's
               front is still ahead of the ego's rear, so a car alongside reads negative
               (down to -(ego_length + obstacle_length)). With no obstacle within
               sensor_range the gap reads sensor_range.
    """
    states = np.asarray(states, dtype=np.float64).reshape(-1, 4)
    config = layout.config
    x, y = states[:, 0], states[:, 1]
    out = np.empty((states.shape[0], OBS_DIM), dtype=np.float32)
    out[:, 0] = y
    out[:, 1] = states[:, 2]
    out[:, 2] = states[:, 3]
    left_lane = y >= 0.0
    out[:, 3] = np.where(left_lane, config.half_width, 0.0) - y
    out[:, 4] = y - np.where(left_lane, 0.0, -config.half_width)
    rear = x - config.ego_length / 2
    front = x + config.ego_length / 2
    half_obstacle = config.obstacle_length / 2
    for lane, xs in enumerate(layout.lane_x_arrays):
        if xs.size == 0:
            out[:, 5 + lane] = config.sensor_range
            continue
        idx = np.searchsorted(xs, rear - half_obstacle, side="right")
        ahead = xs[np.minimum(idx, xs.size - 1)]
        gap = np.where(idx < xs.size, ahead - half_obstacle - front, np.inf)
        out[:, 5 + lane] = np.minimum(gap, config.sensor_range)
    return out
