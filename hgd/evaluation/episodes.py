"""The test drives' episodes (road, start, step cap): fixed by the world and the eval settings
alone, so every policy, every training seed and the expert's reference drives meet "the same
randomly selected obstacle configurations and initializations" (paper Sec. IV-A).

A *fixed layout* is a pair (road_seed, start_lane): the road is `road(world, road_seed)`
(the road WeaveSim.reset(seed=road_seed) draws). Its start is, by eval.starts,
  nominal: `lane_start` -- (ego_start_x, the lane's centre, heading 0, initial_speed);
  random:  `random_start` -- an initialisation in the paper's set S (hgd.evaluation.starts.in_s)
           near the start of that road that the expert recovers from, drawn from the road seed alone.
A *test start* is one such layout with its start: N test starts are the first N fixed layouts of
their seed, so a smaller set is a prefix of a larger one.

Three sets (issue 21: five starts misstate rates 2-3x, so the verdicts rest on many):
  start_episodes  eval.final.starts starts of eval.layout_seed, each drive capped at eval.drive_s:
                  the final novices' table and the verdicts;
  curve_episodes  the first eval.curve_starts of the same starts, capped alike: the learning curves
                  (the curves' last point, the final novice, drives a prefix of the table's starts);
  final_episodes  the paper's drive, kept as its own paper-comparable row: eval.final.layouts layouts
                  of eval.layout_seed + 1, totals over the first eval.final.samples samples (Table II;
                  also the Bhattacharyya comparison's and the fallback's drives).
"""

from __future__ import annotations

import functools

import numpy as np

from hgd.algorithms.rollout import Episode
from hgd.errors import ConfigError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.starts import random_start
from hgd.world.config import LANES, WorldConfig
from hgd.world.layout import Layout, random_layout

Pose = tuple[float, float, float, float]


def road(world: WorldConfig, road_seed: int) -> Layout:
    """The random road of `road_seed`: the same layout `WeaveSim.reset(seed=road_seed)` draws."""
    return random_layout(world, np.random.default_rng(int(road_seed)))


def lane_start(world: WorldConfig, lane: int) -> Pose:
    """The default start in `lane`: (ego_start_x, lane centre, 0, initial_speed)."""
    if lane not in range(LANES):
        raise ConfigError(f"start lane must be 0 (left) or 1 (right), got {lane!r}")
    return (world.ego_start_x, world.lane_center(lane), 0.0, world.initial_speed)


def fixed_layouts(world: WorldConfig, n: int, seed: int) -> list[tuple[int, int]]:
    """n fixed test layouts (road_seed, start_lane), a pure function of (n, seed).

    Pair i is drawn by np.random.default_rng(SeedSequence(seed).spawn(n)[i]): a road seed
    uniform in [0, 2**31), then a start lane uniform in {0, 1}; child i does not depend on
    n, so fixed_layouts(world, k, seed) is a prefix of fixed_layouts(world, n, seed) for k <= n.
    The pairs do not depend on `world`; `world` only realises them (see `road`, `lane_start`).
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ConfigError(f"number of layouts must be a positive integer, got {n!r}")
    pairs = []
    for child in np.random.SeedSequence(int(seed)).spawn(int(n)):
        rng = np.random.default_rng(child)
        pairs.append((int(rng.integers(2**31)), int(rng.integers(LANES))))
    return pairs


@functools.lru_cache(maxsize=4096)
def _random_start(world: WorldConfig, road_seed: int, config: EvalConfig) -> Pose:
    # a start costs its recovery check (~15 ms: pi_H drives eval.start_set.check_s); a stage that draws
    # the curves' starts and then the table's (a prefix of the same starts) checks each start once
    return random_start(world, road(world, road_seed), road_seed, config)


def fixed_episodes(world: WorldConfig, config: EvalConfig, n: int, seed: int, total_samples: int | None = None,
                   max_steps: int | None = None) -> list[Episode]:
    """The episodes of `fixed_layouts(world, n, seed)` with config.starts starts (module docstring).

    Without a cap each drive runs until the env ends it (the end of the road, the time limit,
    the car gone off the road). max_steps caps every drive at that many steps. With
    total_samples (Table II: totals over the first samples) layout j is capped at
    total_samples // n steps, the first total_samples % n layouts one step more, so the caps
    sum to total_samples.
    """
    pairs = fixed_layouts(world, n, seed)
    if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1):
        raise ConfigError(f"max_steps must be a positive integer or None, got {max_steps!r}")
    caps: list[int | None] = [None if max_steps is None else int(max_steps)] * len(pairs)
    if total_samples is not None:
        if isinstance(total_samples, bool) or int(total_samples) != total_samples or total_samples < n:
            raise ConfigError(f"total_samples must be an integer >= the number of layouts ({n}), got {total_samples!r}")
        share, extra = divmod(int(total_samples), int(n))
        caps = [share + (j < extra) for j in range(len(pairs))]
    out = []
    for (road_seed, lane), cap in zip(pairs, caps):
        start = _random_start(world, road_seed, config) if config.starts == "random" else lane_start(world, lane)
        out.append(Episode(road(world, road_seed), start, road_seed, cap))
    return out


def drive_steps(world: WorldConfig, config: EvalConfig) -> int:
    """A test start's step cap: eval.drive_s seconds of the env's steps (at least one)."""
    return max(1, round(config.drive_s / world.dt))


def start_episodes(world: WorldConfig, config: EvalConfig) -> list[Episode]:
    """The table's and the verdicts' episodes: eval.final.starts starts of eval.layout_seed, each
    capped at eval.drive_s (`drive_steps`)."""
    return fixed_episodes(world, config, config.final.starts, config.layout_seed,
                          max_steps=drive_steps(world, config))


def curve_episodes(world: WorldConfig, config: EvalConfig) -> list[Episode]:
    """The learning curves' episodes: the first eval.curve_starts starts of eval.layout_seed (those
    of `start_episodes`, the same caps)."""
    return fixed_episodes(world, config, config.curve_starts, config.layout_seed, max_steps=drive_steps(world, config))


def final_episodes(world: WorldConfig, config: EvalConfig) -> list[Episode]:
    """The paper's drive (Table II): eval.final.layouts layouts of eval.layout_seed + 1,
    eval.final.samples in all."""
    return fixed_episodes(world, config, config.final.layouts, config.layout_seed + 1, config.final.samples)
