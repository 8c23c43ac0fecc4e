"""Obstacle layouts: where the stationary cars stand, and fast queries on them.

Obstacles are kept sorted by x, overall and per lane, so that every query the
simulation makes per step (collision candidates, the leading obstacle in each lane)
is a binary search: a 10 km road steps as fast as a 1 km one.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hgd.errors import ConfigError
from hgd.world.config import LANES, WorldConfig
from hgd.world.geometry import ego_box_overlaps


@dataclass(frozen=True)
class Obstacle:
    x: float  # centre (m)
    lane: int  # 0 left, 1 right


class Layout:
    """The obstacles of one road, with O(log n) spatial queries."""

    def __init__(self, obstacles: Sequence[Obstacle] | np.ndarray, config: WorldConfig) -> None:
        if isinstance(obstacles, np.ndarray):
            if obstacles.ndim != 2 or obstacles.shape[1] != 2:
                raise ConfigError(f"obstacles array must have shape (n, 2) as (x, lane), got {obstacles.shape}")
            for i, lane in enumerate(obstacles[:, 1]):
                if lane not in range(LANES):  # a fractional lane is refused, not truncated
                    raise ConfigError(f"obstacles[{i}].lane must be 0 (left) or 1 (right), got {lane}")
            obstacles = [Obstacle(float(x), int(lane)) for x, lane in obstacles]
        obstacles = list(obstacles)
        for i, ob in enumerate(obstacles):
            if not isinstance(ob, Obstacle):
                raise ConfigError(f"obstacles[{i}] must be an Obstacle(x, lane), got {ob!r}")
            if isinstance(ob.lane, bool) or ob.lane not in range(LANES):
                raise ConfigError(f"obstacles[{i}].lane must be 0 (left) or 1 (right), got {ob.lane!r}")
            if isinstance(ob.x, bool) or not isinstance(ob.x, (int, float, np.number)) or not np.isfinite(ob.x):
                raise ConfigError(f"obstacles[{i}].x must be a finite number, got {ob.x!r}")
        ordered = sorted(obstacles, key=lambda ob: (ob.x, ob.lane))
        self.config = config
        self.obstacles: tuple[Obstacle, ...] = tuple(ordered)
        self.xs: list[float] = [ob.x for ob in ordered]
        self.ys: list[float] = [config.lane_center(ob.lane) for ob in ordered]
        self.lane_xs: tuple[list[float], ...] = tuple([ob.x for ob in ordered if ob.lane == k] for k in range(LANES))
        self.lane_x_arrays = tuple(np.asarray(xs, dtype=np.float64) for xs in self.lane_xs)
        # centre distance along x beyond which the ego box (any heading) cannot touch an obstacle
        self.reach = (config.ego_length + config.obstacle_length + config.ego_width + config.obstacle_width) / 2

    def __len__(self) -> int:
        return len(self.obstacles)

    def as_array(self) -> np.ndarray:
        """(n, 2) array of (x, lane)."""
        return np.array([[ob.x, ob.lane] for ob in self.obstacles], dtype=np.float64).reshape(-1, 2)

    def indices_near(self, x: float, radius: float) -> range:
        """Indices of obstacles whose centre lies within `radius` of x along the road."""
        return range(bisect_left(self.xs, x - radius), bisect_right(self.xs, x + radius))

    def overlapping(self, x: float, y: float, theta: float) -> int:
        """Index of an obstacle the ego's box at (x, y, theta) overlaps (the first by x), or -1.

        The one definition of "the ego touches an obstacle": candidates by `indices_near`
        within `reach`, each tested by `hgd.world.geometry.ego_box_overlaps`.
        """
        xs, ys, config = self.xs, self.ys, self.config
        for i in self.indices_near(x, self.reach):
            if ego_box_overlaps(x, y, theta, xs[i], ys[i], config):
                return i
        return -1

    def first_uncleared(self, rear_x: float, start: int = 0) -> int:
        """Index of the first obstacle whose front bumper is still ahead of `rear_x` (len if none)."""
        return bisect_right(self.xs, rear_x - self.config.obstacle_length / 2, lo=start)


def refuse_overlaps(obstacles: Sequence[Obstacle], config: WorldConfig) -> None:
    """ConfigError naming two obstacles (indices as given) that stand in one lane closer than a car's
    length: no road has them. (A Layout itself holds any obstacles: its queries are defined for all.)"""
    last: dict[int, int] = {}  # lane -> the index of its previous obstacle along x
    for i in sorted(range(len(obstacles)), key=lambda i: (obstacles[i].x, obstacles[i].lane)):
        j = last.get(obstacles[i].lane)
        if j is not None and obstacles[i].x - obstacles[j].x < config.obstacle_length:
            raise ConfigError(
                f"obstacles[{j}] (x={obstacles[j].x}) and obstacles[{i}] (x={obstacles[i].x}) overlap in lane "
                f"{obstacles[i].lane}: cars in one lane stand at least obstacle_length {config.obstacle_length} m apart"
            )
        last[obstacles[i].lane] = i


def random_layout(config: WorldConfig, rng: np.random.Generator) -> Layout:
    """The paper's training roads: an obstacle every spacing +- jitter metres, lane uniform at random."""
    obstacles: list[Obstacle] = []
    x = config.first_obstacle_x
    last = config.road_length - config.end_clearance
    while x <= last:
        obstacles.append(Obstacle(float(x), int(rng.integers(LANES))))
        x += config.obstacle_spacing + rng.uniform(-config.obstacle_jitter, config.obstacle_jitter)
    return Layout(obstacles, config)
