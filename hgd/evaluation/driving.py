"""Test drives of a policy on fixed roads: learning curves (paper Figs. 3-4), driving
performance and trajectories (Table II, Fig. 6), steering samples for the Bhattacharyya
metric.

A *fixed layout* is a pair (road_seed, start_lane): the road is
`random_layout(world, np.random.default_rng(road_seed))` (the road `WeaveEnv.reset(seed=
road_seed)` draws) and the ego starts at (ego_start_x, lane centre, 0, initial_speed).
The same pairs serve every policy, so every novice is tested on "the same eight randomly
selected obstacle configurations and initializations" (paper Sec. IV-A).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hgd.errors import ConfigError, DataError
from hgd.evaluation.metrics import EventSummary, event_summary, mean_and_se, pool_summaries
from hgd.world.config import LANES, WorldConfig
from hgd.world.env import WeaveEnv
from hgd.world.layout import Layout, random_layout

Progress = Callable[[int], None]
Pose = tuple[float, float, float, float]


@dataclass(frozen=True)
class Drive:
    """Per-step record of one rollout of T steps.

    states[t]:          (x, y, theta, speed) at the start of step t (what the policy acted on)
    actions[t]:         the executed action (steering rad, speed command m/s), after the env's clipping
    doubts[t]:          the novice's doubt at states[t]; NaN for a policy that is not a novice
    collision_start[t]: a collision began during step t (the env's info["collision_start"])
    off_road[t]:        the centre of mass was off the road at the end of step t, or left it during
                        step t (a sub-step excursion counts as one step off road)
    departure_start[t]: off_road[t] and not off_road[t-1] (and off_road[0] for t = 0): the first
                        step of each off-road run. This is the env's info["departure_start"] except
                        that a start off the road counts as a departure at step 0 and a re-departure
                        within the step in which the car regained the road merges into the run
                        (per-step arrays cannot resolve it)
    distance[t]:        metres travelled during step t
    dt:                 seconds per step; layout: the obstacles
    """

    states: np.ndarray
    actions: np.ndarray
    doubts: np.ndarray
    collision_start: np.ndarray
    departure_start: np.ndarray
    off_road: np.ndarray
    distance: np.ndarray
    dt: float
    layout: Layout

    def __len__(self) -> int:
        return int(self.distance.shape[0])

    @property
    def summary(self) -> EventSummary:
        """Counts, metres and per-metre rates of this rollout (metrics.event_summary)."""
        return event_summary(self.distance, self.collision_start, self.departure_start, self.off_road, self.dt)


def road(world: WorldConfig, road_seed: int) -> Layout:
    """The random road of `road_seed`: the same layout `WeaveEnv.reset(seed=road_seed)` draws."""
    return random_layout(world, np.random.default_rng(int(road_seed)))


def lane_start(world: WorldConfig, lane: int) -> Pose:
    """The env's default start in `lane`: (ego_start_x, lane centre, 0, initial_speed)."""
    if lane not in range(LANES):
        raise ConfigError(f"start lane must be 0 (left) or 1 (right), got {lane!r}")
    return (world.ego_start_x, world.lane_center(lane), 0.0, world.initial_speed)


def _is_novice(policy: Any) -> bool:
    return callable(getattr(policy, "act_and_doubt", None))


def drive(
    policy: Any,
    world: WorldConfig,
    *,
    seed: int | None = None,
    layout: Layout | None = None,
    start: Sequence[float] | None = None,
    max_steps: int | None = None,
) -> Drive:
    """Roll `policy` out in `WeaveEnv(world=world)` and record every step.

    policy: a novice (has `act_and_doubt(obs) -> (action, doubt)`, acts on the observation)
    or an expert-like object (has `act(state, layout) -> action`, acts on the full state;
    `reset(seed)` is called first and `feedback(True)` after every action when present, so
    a SimulatedHuman drives with full authority). The env is reset with `seed` and the
    options {"obstacles": layout, "ego": start} for those given (a missing layout is the
    seed's random road, a missing start the env's default in a random lane). The rollout
    ends when the env terminates or truncates, or after `max_steps` steps (>= 1).
    """
    if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1):
        raise ConfigError(f"max_steps must be a positive integer or None, got {max_steps!r}")
    novice = _is_novice(policy)
    if not novice and not callable(getattr(policy, "act", None)):
        raise ConfigError(f"policy {type(policy).__name__} has neither act_and_doubt(obs) nor act(state, layout)")
    env = WeaveEnv(world=world)
    options: dict[str, Any] = {}
    if layout is not None:
        options["obstacles"] = layout
    if start is not None:
        options["ego"] = tuple(float(v) for v in start)
    obs, _ = env.reset(seed=seed, options=options)
    if not novice and callable(getattr(policy, "reset", None)):
        policy.reset(seed)
    feedback = None if novice else getattr(policy, "feedback", None)

    states, actions, doubts = [], [], []
    collision, off_road, distance = [], [], []
    limit = math.inf if max_steps is None else int(max_steps)
    done = False
    while not done and len(states) < limit:
        state = env.state
        if novice:
            action, doubt = policy.act_and_doubt(obs)
        else:
            action, doubt = policy.act(state, env.layout), math.nan
            if callable(feedback):
                feedback(True)
        obs, _, terminated, truncated, info = env.step(action)
        states.append(state)
        actions.append(env.last_action)
        doubts.append(float(doubt))
        collision.append(info["collision_start"])
        off_road.append(info["off_road"] or info["departure_start"])
        distance.append(info["distance"])
        done = terminated or truncated
    off = np.asarray(off_road, dtype=bool)
    return Drive(
        states=np.asarray(states, dtype=np.float64).reshape(-1, 4),
        actions=np.asarray(actions, dtype=np.float64).reshape(-1, 2),
        doubts=np.asarray(doubts, dtype=np.float64),
        collision_start=np.asarray(collision, dtype=bool),
        departure_start=off & ~np.concatenate(([False], off[:-1])),
        off_road=off,
        distance=np.asarray(distance, dtype=np.float64),
        dt=world.dt,
        layout=env.layout,
    )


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


def drive_layout(policy: Any, world: WorldConfig, pair: tuple[int, int], max_steps: int | None = None) -> Drive:
    """drive() on the fixed layout `pair` = (road_seed, start_lane); road_seed also seeds the expert."""
    road_seed, lane = pair
    return drive(policy, world, seed=road_seed, layout=road(world, road_seed), start=lane_start(world, lane),
                 max_steps=max_steps)


def _rate_mean_se(rates: list[float]) -> float:
    finite = [r for r in rates if math.isfinite(r)]
    return mean_and_se(finite)[1] if finite else math.nan


def learning_curve_point(
    novice: Any, world: WorldConfig, layouts: Sequence[tuple[int, int]], progress: Progress | None = None
) -> dict[str, float]:
    """One point of the learning curves: `novice` drives each fixed layout to the end of the road.

    collision_rate, departure_rate: pooled over layouts, total events / total metres (NaN
    if no metre was driven); collision_rate_se, departure_rate_se: standard error of the
    mean of the per-layout rates (metrics.mean_and_se; a layout with no distance has no
    rate and is left out; 0 for a single layout). Also metres, collisions, departures
    (totals) and layouts (how many). progress(k) after each layout, k = layouts done.
    """
    if not layouts:
        raise DataError("layouts: need at least one fixed layout")
    summaries = []
    for k, pair in enumerate(layouts, 1):
        summaries.append(drive_layout(novice, world, pair).summary)
        if progress is not None:
            progress(k)
    pooled = pool_summaries(summaries)
    return {
        "collision_rate": pooled.collision_rate,
        "departure_rate": pooled.departure_rate,
        "collision_rate_se": _rate_mean_se([s.collision_rate for s in summaries]),
        "departure_rate_se": _rate_mean_se([s.departure_rate for s in summaries]),
        "metres": float(pooled.metres),
        "collisions": int(pooled.collisions),
        "departures": int(pooled.departures),
        "layouts": len(summaries),
    }


def totals(summary: EventSummary) -> dict[str, float]:
    """The Table I/II quantities of a (pooled) summary: collisions, collision_rate, departures,
    departure_rate, metres, departure_duration_s (mean length of an off-road run, NaN if none),
    samples (steps)."""
    return {
        "collisions": int(summary.collisions),
        "collision_rate": summary.collision_rate,
        "departures": int(summary.departures),
        "departure_rate": summary.departure_rate,
        "metres": float(summary.metres),
        "departure_duration_s": summary.departure_duration_s,
        "samples": int(summary.steps),
    }


def driving_performance(
    policy: Any,
    world: WorldConfig,
    layouts: Sequence[tuple[int, int]],
    total_samples: int,
    progress: Progress | None = None,
) -> tuple[dict[str, float], list[Drive]]:
    """Table II: totals over the first `total_samples` steps, shared out over the fixed layouts.

    Layout j is driven for total_samples // n steps, the first total_samples % n layouts
    one step more, so the shares sum to total_samples; a drive that reaches the end of
    the road first contributes fewer (`samples` in the result says how many were driven).
    Returns (totals of the pooled drives, see `totals`; the drives, in layout order).
    progress(k) after each layout.
    """
    if not layouts:
        raise DataError("layouts: need at least one fixed layout")
    n = len(layouts)
    if isinstance(total_samples, bool) or int(total_samples) != total_samples or total_samples < n:
        raise ConfigError(f"total_samples must be an integer >= the number of layouts ({n}), got {total_samples!r}")
    share, extra = divmod(int(total_samples), n)
    drives = []
    for k, pair in enumerate(layouts):
        drives.append(drive_layout(policy, world, pair, max_steps=share + (k < extra)))
        if progress is not None:
            progress(k + 1)
    return totals(pool_summaries(d.summary for d in drives)), drives


def steering_samples(drives: Sequence[Drive]) -> np.ndarray:
    """The executed steering angles (rad) of all drives, concatenated in order."""
    if not drives:
        return np.empty(0, dtype=np.float64)
    return np.concatenate([d.actions[:, 0] for d in drives])
