"""The novice's observation o = O(x): the paper's seven features, from the geometry."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hgd.world.config import WorldConfig
from hgd.world.geometry import OBS_DIM, OBS_NAMES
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
    out, key, front = _pose_features(states, config)
    for lane, xs in enumerate(layout.lane_x_arrays):
        if xs.size == 0:
            out[:, 5 + lane] = config.sensor_range
            continue
        idx = np.searchsorted(xs, key, side="right")
        out[:, 5 + lane] = _gap(xs[np.minimum(idx, xs.size - 1)], idx < xs.size, front, config)
    return out


def feature_ranges(config: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of each observation feature, float64 (OBS_DIM,) each: its physical range in the
    world `config` describes, known before any data (the novice's input scale, hgd.novice: the half
    range; issue 23: a scale from the data's spread read a feature that barely varied in D as tens of
    standard deviations at a test start).

      y                 [-half_width, half_width]: the road, edge to edge (m)
      theta             [-pi/2, pi/2]: every heading of a car driving along the road (rad)
      speed             [0, max_speed]: the speed commands' range (m/s)
      l_left, l_right   [0, lane_width]: the centre within its lane (m)
      d_left, d_right   [-(ego_length + obstacle_length), sensor_range]: from a car alongside to
                        nothing within the sensor's range (m)
    """
    alongside = -(config.ego_length + config.obstacle_length)
    low = np.array([-config.half_width, -math.pi / 2, 0.0, 0.0, 0.0, alongside, alongside])
    high = np.array([config.half_width, math.pi / 2, config.max_speed, config.lane_width, config.lane_width,
                     config.sensor_range, config.sensor_range])
    return low, high


def implausible(obs: np.ndarray, config: WorldConfig) -> str | None:
    """What makes observations (N, OBS_DIM) impossible in the world `config`, or None: a feature
    beyond its physical range (feature_ranges) by more than that range's width. Every drive stays
    within the range itself (a car off the road by env.offroad_limit included); a value past the
    margin is a forged or corrupted file, which the novice's input scale would otherwise take in."""
    low, high = feature_ranges(config)
    width = high - low
    bad = (obs < low - width) | (obs > high + width)
    if not bad.any():
        return None
    row, col = (int(i) for i in np.argwhere(bad)[0])
    return (f"observation feature {OBS_NAMES[col]!r} is {float(obs[row, col]):.6g} at row {row}, outside "
            f"[{low[col] - width[col]:.6g}, {high[col] + width[col]:.6g}] (its physical range "
            f"[{low[col]:.6g}, {high[col]:.6g}] and that range's width again on either side)")


def observe_each(states: np.ndarray, lanes: Sequence[tuple[np.ndarray, np.ndarray]], config: WorldConfig) -> np.ndarray:
    """`observe` of state i on its own road, for states (B, 4) on B roads at once -> (B, 7) float32.

    lanes[k] = (xs, sizes): xs (B, K) row i holds the obstacle centres of road i's lane k in
    increasing order, padded on the right with +inf to K columns (K >= 1), sizes (B,) how many
    of them are real. Row i equals observe(states[i:i + 1], layout_i) bit for bit."""
    states = np.asarray(states, dtype=np.float64).reshape(-1, 4)
    out, key, front = _pose_features(states, config)
    rows = np.arange(states.shape[0])
    for lane, (xs, sizes) in enumerate(lanes):
        idx = (xs <= key[:, None]).sum(axis=1)  # searchsorted(xs_i, key_i, side="right") for each row
        ahead = xs[rows, np.minimum(idx, np.maximum(sizes - 1, 0))]
        out[:, 5 + lane] = _gap(ahead, idx < sizes, front, config)  # sensor_range where a lane is empty
    return out


def _pose_features(states: np.ndarray, config: WorldConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(observations with y, theta, speed, l_left and l_right filled, the x an obstacle's centre
    must exceed to lead, the ego's front bumper x)."""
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
    return out, rear - config.obstacle_length / 2, front


def _gap(ahead: np.ndarray, leading: np.ndarray, front: np.ndarray, config: WorldConfig) -> np.ndarray:
    """The gap reading to the leading obstacle at centre `ahead` (where `leading`, else none)."""
    gap = np.where(leading, ahead - config.obstacle_length / 2 - front, np.inf)
    return np.minimum(gap, config.sensor_range)
