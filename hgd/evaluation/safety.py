"""Safety inside and outside the estimated permitted set (paper Sec. IV-B, Table I).

P̂ = {x : d_N(O(x)) <= tau} (the novice is confident), P̂' its complement. Initialisations
are drawn from a conservative set S intersected with each, and the novice is rolled out
from each; the paper finds collision and departure rates 12x and 20x higher, and
departures 2.3x longer, when it starts in P̂'.

S (with EvalConfig's settings; x is the road coordinate, the road is random):
    |y| <= y_range (start_set.y_range; unset: the car's body on the road),  |theta| <= start_set.heading_deg,
    speed in [start_set.speed_min, start_set.speed_max],
    min(d_left, d_right) in [0, start_set.obstacle_distance)   (gaps as hgd.world.observe reads them),
and the ego's box does not already overlap an obstacle.

Deviation from the paper: it writes max(d_l, d_r) < 8 m, which no state satisfies on its
roads (and ours): consecutive obstacles are at least spacing - jitter = 25 m apart, so
both lanes never have an obstacle within 8 m ahead at once. We read it as "an obstacle
within start_set.obstacle_distance ahead in either lane": the nearer leading gap is in
[0, d), so no obstacle is alongside (a negative gap) and one is close ahead.
The paper's y range is [-6, 6] m on a wider road; ours follows the road (2.25 m keeps the
ego's body on our 6 m road). The same S gives the test drives their starts (eval.starts=random,
hgd.evaluation.driving.random_start).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hgd.algorithms.rollout import Episode
from hgd.errors import ConfigError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import drive_episodes, empty_summary, road, summarise
from hgd.evaluation.starts import in_s, y_range
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout
from hgd.world.observation import observe

Progress = Callable[[int], None]
GROUPS = ("inside", "outside")


@dataclass(frozen=True)
class SafetyGroup:
    """Initialisations of one side of tau: states (n, 4) of (x, y, theta, speed), their
    doubts (n,) and road_seeds (n,) (the layout is `hgd.evaluation.driving.road(world, seed)`)."""

    states: np.ndarray
    doubts: np.ndarray
    road_seeds: np.ndarray

    def __len__(self) -> int:
        return int(self.states.shape[0])


@dataclass(frozen=True)
class SafetySample:
    """Initialisations in P̂ ∩ S (`inside`, doubt <= tau) and P̂' ∩ S (`outside`, doubt > tau).

    requested: n_each; shortfall: {"inside": missing, "outside": missing}, how many each
    group lacks of n_each because max_batches ran out (0 when full); batches and
    candidates: how many batches and candidate states were drawn; accepted: candidates
    in S (before the doubt split).
    """

    tau: float
    inside: SafetyGroup
    outside: SafetyGroup
    requested: int
    batches: int
    candidates: int
    accepted: int
    shortfall: dict[str, int] = field(default_factory=dict)

    def group(self, name: str) -> SafetyGroup:
        if name not in GROUPS:
            raise ConfigError(f"safety group must be one of {GROUPS}, got {name!r}")
        return getattr(self, name)


def sample_initialisations(
    novice: object,
    world: WorldConfig,
    tau: float,
    n_each: int,
    seed: int,
    config: EvalConfig | None = None,
    *,
    max_batches: int | None = None,
    batch_size: int | None = None,
    progress: Progress | None = None,
) -> SafetySample:
    """Rejection-sample n_each initialisations from each of P̂ ∩ S and P̂' ∩ S.

    Batch b (b = 0, 1, ...) uses rng = default_rng(SeedSequence([seed, b])): a road seed
    uniform in [0, 2**31) (a fresh random road per batch), then batch_size candidates
    uniform on x in [0, road_length), y in ±y_range, theta in ±start_set.heading_deg,
    speed in [start_set.speed_min, start_set.speed_max]. Candidates outside S (in_s) are
    rejected; the rest get their doubt in one batched novice.doubt(observe(...)) call and
    go to `inside` (doubt <= tau) or `outside` (doubt > tau), in draw order. So that no group
    comes from a handful of roads, one batch (one road) adds at most
    ceil(n_each / config.safety.roads) states to each group (its first ones in draw order):
    a full group spans at least min(n_each, safety.roads) batches, each its own random road.
    Stops when both
    groups hold n_each or after max_batches batches (config.safety.max_batches by default),
    reporting what is missing in `shortfall`.
    Deterministic for (novice, world, tau, n_each, seed, config). progress(b) after batch b.
    """
    config = config or EvalConfig()
    max_batches = config.safety.max_batches if max_batches is None else max_batches
    batch_size = config.safety.batch_size if batch_size is None else batch_size
    for name, value in (("n_each", n_each), ("max_batches", max_batches), ("batch_size", batch_size)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ConfigError(f"{name} must be a positive integer, got {value!r}")
    if not isinstance(tau, (int, float, np.floating)) or not math.isfinite(tau) or tau < 0:
        raise ConfigError(f"tau must be a finite number >= 0, got {tau!r}")
    heading, lateral = math.radians(config.start_set.heading_deg), y_range(world, config)
    per_road = -(-int(n_each) // int(config.safety.roads))  # ceil(n_each / safety.roads)
    found: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {g: [] for g in GROUPS}
    counts = dict.fromkeys(GROUPS, 0)
    candidates = accepted = batches = 0
    while batches < max_batches and min(counts.values()) < n_each:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), batches]))
        road_seed = int(rng.integers(2**31))
        layout = road(world, road_seed)
        states = np.column_stack([
            rng.uniform(0.0, world.road_length, batch_size),
            rng.uniform(-lateral, lateral, batch_size),
            rng.uniform(-heading, heading, batch_size),
            rng.uniform(config.start_set.speed_min, config.start_set.speed_max, batch_size),
        ])
        batches += 1
        candidates += batch_size
        states = states[in_s(states, layout, config)]
        accepted += len(states)
        if len(states):
            doubts = np.asarray(novice.doubt(observe(states, layout)), dtype=np.float64).reshape(-1)
            for name, mask in (("inside", doubts <= tau), ("outside", doubts > tau)):
                take = np.flatnonzero(mask)[: min(per_road, n_each - counts[name])]
                if take.size:
                    found[name].append((states[take], doubts[take], np.full(take.size, road_seed, dtype=np.int64)))
                    counts[name] += take.size
        if progress is not None:
            progress(batches)

    def group(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> SafetyGroup:
        if not parts:
            return SafetyGroup(np.empty((0, 4)), np.empty(0), np.empty(0, dtype=np.int64))
        return SafetyGroup(*(np.concatenate(cols) for cols in zip(*parts)))

    return SafetySample(
        tau=float(tau), inside=group(found["inside"]), outside=group(found["outside"]), requested=int(n_each),
        batches=batches, candidates=candidates, accepted=accepted,
        shortfall={g: int(n_each - counts[g]) for g in GROUPS},
    )


def ratio(outside: float, inside: float) -> float:
    """outside / inside; inf when inside == 0 < outside; NaN when both are 0 or either is NaN."""
    if math.isnan(outside) or math.isnan(inside):
        return math.nan
    if inside == 0:
        return math.inf if outside > 0 else math.nan
    return outside / inside


def safety_evaluation(
    novice: object, world: WorldConfig, sample: SafetySample, horizon_s: float, config: EvalConfig | None = None,
    progress: Progress | None = None,
) -> dict:
    """Table I: roll the novice out for horizon_s seconds (round(horizon_s / dt) steps, fewer if
    the road ends) from every initialisation of `sample`, on its road (driving.drive_episodes).

    Returns {"inside": g, "outside": g, "ratios": r, "tau": tau, "horizon_s": horizon_s} with
    g = {n, **driving.summarise of the group's rollouts} (collisions, collision_rate, departures,
    departure_rate, departure_duration_s, stalls, stall_rate, metres, samples, progress, ...:
    rates are total events / total metres; departure_duration_s is the mean length of an
    off-road run; rates and duration are NaN for an empty group or when nothing happened to
    measure) and r = outside / inside for
    collision_rate, departure_rate, departure_duration_s (see `ratio`: inf when inside is 0
    and outside positive, NaN when both are 0 or either is NaN). progress(k) after each rollout.
    """
    if not isinstance(horizon_s, (int, float)) or not math.isfinite(horizon_s) or horizon_s <= 0:
        raise ConfigError(f"horizon_s must be a positive number, got {horizon_s!r}")
    steps = max(1, round(horizon_s / world.dt))
    config = config or EvalConfig()
    out: dict = {"tau": sample.tau, "horizon_s": float(horizon_s)}
    done = 0
    for name in GROUPS:
        g = sample.group(name)
        layouts: dict[int, Layout] = {}
        episodes = []
        for state, road_seed in zip(g.states, g.road_seeds):
            key = int(road_seed)
            if key not in layouts:
                layouts[key] = road(world, key)
            episodes.append(Episode(layouts[key], tuple(float(v) for v in state), key, steps))
        if episodes:
            report = None if progress is None else (lambda k, before=done: progress(before + k))
            records = drive_episodes(novice, world, episodes, progress=report)
            out[name] = {"n": len(episodes), **summarise(records, world, config, episodes)}
        else:
            out[name] = {"n": 0, **empty_summary()}
        done += len(episodes)
    out["ratios"] = {
        key: ratio(out["outside"][key], out["inside"][key])
        for key in ("collision_rate", "departure_rate", "departure_duration_s")
    }
    return out


__all__ = ["GROUPS", "SafetyGroup", "SafetySample", "in_s", "ratio", "safety_evaluation", "sample_initialisations"]
