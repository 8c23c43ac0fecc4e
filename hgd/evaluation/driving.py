"""Test drives of a policy on fixed episodes: learning curves (paper Figs. 3-4), driving
performance and trajectories (Table II, Fig. 6), steering samples for the Bhattacharyya
metric.

Every drive is a rollout of the one loop, hgd.algorithms.rollout.collect, on given
episodes (road, start, step cap): a novice drives alone (NoviceOnlyGate: nothing labelled,
no takeover, no expert), an expert (pi_H, a SimulatedHuman) alone (ExpertOnlyGate, reset
with the road seed and told after every action that it drives). Drives come back as
Records, rollout j being episode j. A novice's drives are stepped together
(hgd.algorithms.together.drive_together, on hgd.world.batch.BatchSim), which gives collect's Records byte for
byte in a fraction of the time once there are tens of them (benchmarks/bench_batch.py).

The episodes (which roads, starts and step caps) are hgd.evaluation.episodes' (re-exported here):
the same for every policy, training seed and the expert's reference drives.

Summaries (`summarise`) pool a set of drives: counts, per-metre rates, stalls, metres,
mean speed, progress and the share of time on the lane line (see `summarise` for the definitions).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hgd.algorithms.gates import ExpertOnlyGate, NoviceOnlyGate
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Episode, collect
from hgd.algorithms.together import drive_together
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.episodes import (  # noqa: F401  (re-exported: the drives' episodes)
    curve_episodes,
    drive_steps,
    final_episodes,
    fixed_episodes,
    fixed_layouts,
    lane_start,
    road,
    start_episodes,
)
from hgd.evaluation.bhattacharyya import steering_counts
from hgd.evaluation.metrics import EventSummary, event_summary, mean_and_se
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim

Progress = Callable[[int], None]


def drive_episodes(policy: Any, world: WorldConfig, episodes: Sequence[Episode], progress: Progress | None = None,
                   *, together: bool = True) -> Records:
    """`policy` drives each episode alone; returns every step (rollout j drove episodes[j]).

    policy: a novice (has act_and_doubt(obs) -> (action, doubt)), driven by `drive_together`
    (or, with together=False, by collect on the episodes: the same Records, byte for byte), or an
    expert (reset(seed), act(state, layout), feedback(executed): reset with the episode's road
    seed, told True after every action, as a SimulatedHuman driving with full authority; always
    by collect). progress(k) after the k-th drive to end.
    """
    if not episodes:
        raise DataError("episodes: need at least one episode to drive")
    is_novice = callable(getattr(policy, "act_and_doubt", None))
    if not is_novice and not callable(getattr(policy, "act", None)):
        raise ConfigError(f"policy {type(policy).__name__} has neither act_and_doubt(obs) nor act(state, layout)")
    if is_novice and together:
        return drive_together(policy, world, episodes, progress)
    done = [0]

    def ended(_: Records) -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0])

    sim = WeaveSim(world=world)
    if is_novice:
        return collect(sim, None, NoviceOnlyGate(), policy, seed=0, epoch=0, episodes=episodes, on_rollout_end=ended)
    return collect(sim, policy, ExpertOnlyGate(), None, seed=0, epoch=0, episodes=episodes, on_rollout_end=ended)


def split_drives(records: Records) -> list[Records]:
    """The drives (rollouts) of `records`, in order."""
    if len(records) == 0:
        return []
    cuts = np.flatnonzero(np.diff(records.rollout) != 0) + 1
    bounds = [0, *cuts.tolist(), len(records)]
    return [records.select(slice(a, b)) for a, b in zip(bounds[:-1], bounds[1:])]


def events(records: Records, world: WorldConfig, config: EvalConfig) -> EventSummary:
    """Counts of `records` (one or more drives). A departure is the first step of an off-road
    run, off road meaning the centre ended the step off the road or left it during the step
    (a sub-step excursion counts as one step off road); a drive that starts off the road departs
    at its step 0. A stall: speed < eval.start_set.stall_speed for >= eval.start_set.stall_time_s (metrics.event_summary)."""
    first = np.concatenate(([True], np.diff(records.rollout) != 0))
    return event_summary(records.distance, records.collision_start, records.off_road | records.departure_start,
                         world.dt, rollout_start=first, speed=records.state[:, 3], stall_speed=config.start_set.stall_speed,
                         stall_time_s=config.start_set.stall_time_s)


def on_lane_line(records: Records, world: WorldConfig) -> np.ndarray:
    """(T,) bools: at step t the car straddles the lane line (y = 0) with no car beside it -- its body's
    lateral extent (ego_width |cos theta| + ego_length |sin theta|) / 2 about y covers the line, and no
    obstacle is alongside (the observation's d_left and d_right both >= 0: a car beside reads negative).
    Where the cars in the two lanes leave a gap wider than the ego, driving along the line never hits
    anything (issue 23: BC spent 95.8 % of its test steps there in such a world, the expert 2.4 %)."""
    y, theta = records.state[:, 1], records.state[:, 2]
    half = (world.ego_width * np.abs(np.cos(theta)) + world.ego_length * np.abs(np.sin(theta))) / 2
    return (np.abs(y) < half) & (np.minimum(records.obs[:, 5], records.obs[:, 6]) >= 0)


def _progress(drive: Records, episode: Episode, world: WorldConfig) -> tuple[float, float]:
    """(metres of road covered, nominal metres) of one drive: the nominal distance is from the
    start x to the road's end (x = road_length - ego_length, where the env ends a drive), or, for
    a drive capped at N steps, at most N * dt * initial_speed (the horizon at the expert's
    nominal speed). Covered: the x after the last step (its start x plus its metres, exact for
    a straight last step) minus the start x, clipped to [0, nominal]."""
    x0 = float(drive.state[0, 0])
    nominal = max(0.0, world.road_length - world.ego_length - x0)
    if episode.max_steps is not None:
        nominal = min(nominal, episode.max_steps * world.dt * world.initial_speed)
    covered = float(drive.state[-1, 0]) + float(drive.distance[-1]) - x0
    return min(max(covered, 0.0), nominal), nominal


def summarise(records: Records, world: WorldConfig, config: EvalConfig, episodes: Sequence[Episode]) -> dict[str, Any]:
    """The pooled summary of drives of `episodes` (records' rollout j drove episodes[j]).

    collisions, departures, stalls (counts, see `events`); collision_rate, departure_rate
    (per metre, NaN when no metre was driven: never a 0/0 perfect score); stall_rate (per
    metre with metres floored at 1 m, so a policy that stops gets a large rate, not 0/0) and
    stalls_per_minute (per minute driven); departure_duration_s (mean length of an off-road
    run, NaN if none); metres; samples (steps); mean_speed (metres / seconds driven);
    progress = sum of metres of road covered / sum of nominal metres over the drives (see
    `_progress`: 1 = every drive reached the end of its road or covered its capped horizon at
    the nominal speed; a stopped policy scores ~0); lane_line_share = the share of the steps (of
    driving time) on the lane line with no car beside (`on_lane_line`), NaN for no step.
    """
    s = events(records, world, config)
    covered = nominal = 0.0
    for drive in split_drives(records):
        c, n = _progress(drive, episodes[int(drive.rollout[0])], world)
        covered, nominal = covered + c, nominal + n
    return {
        "collisions": int(s.collisions), "collision_rate": s.collision_rate,
        "departures": int(s.departures), "departure_rate": s.departure_rate,
        "departure_duration_s": s.departure_duration_s,
        "stalls": int(s.stalls), "stall_rate": s.stall_rate, "stalls_per_minute": s.stalls_per_minute,
        "metres": float(s.metres), "samples": int(s.steps),
        "mean_speed": s.metres / s.duration_s if s.duration_s > 0 else math.nan,
        "progress": covered / nominal if nominal > 0 else math.nan,
        "lane_line_share": int(on_lane_line(records, world).sum()) / s.steps if s.steps else math.nan,
    }


#: per_start's keys: per test start, the counts and metres `summarise` pools
PER_START = ("collisions", "departures", "stalls", "metres", "samples", "covered", "nominal", "lane_line")


def per_start(records: Records, world: WorldConfig, config: EvalConfig, episodes: Sequence[Episode]
              ) -> dict[str, list]:
    """Per test start (episode j, in order): {key: [value of start j]} for each key of PER_START --
    its collisions, departures, stalls (`events` of its drive alone), metres, samples (steps), and
    covered and nominal metres (`_progress`), and its steps on the lane line (`on_lane_line`). Summed over
    the starts, they give `summarise`'s counts,
    metres and samples (a stall is a drive's own, so the sum is the pooled count), and its rates
    as sums' ratios; the bootstrap over starts (hgd.evaluation.stats.nested_bootstrap) resamples them."""
    out: dict[str, list] = {k: [] for k in PER_START}
    for drive in split_drives(records):
        s = events(drive, world, config)
        covered, nominal = _progress(drive, episodes[int(drive.rollout[0])], world)
        for key, value in zip(PER_START, (int(s.collisions), int(s.departures), int(s.stalls), float(s.metres),
                                          int(s.steps), covered, nominal, int(on_lane_line(drive, world).sum()))):
            out[key].append(value)
    return out


def empty_summary() -> dict[str, Any]:
    """`summarise`'s keys for no drive at all: counts 0, rates and means NaN."""
    counts = ("collisions", "departures", "stalls", "samples")
    keys = ("collision_rate", "departure_rate", "departure_duration_s", "stall_rate", "stalls_per_minute", "mean_speed",
            "progress", "lane_line_share")
    return {**dict.fromkeys(counts, 0), **dict.fromkeys(keys, math.nan), "metres": 0.0}


def _rate_se(rates: list[float]) -> float:
    finite = [r for r in rates if math.isfinite(r)]
    return mean_and_se(finite)[1] if finite else math.nan


def learning_curve_point(novice: Any, world: WorldConfig, episodes: Sequence[Episode], config: EvalConfig,
                         progress: Progress | None = None) -> dict[str, Any]:
    """One point of the learning curves: `novice` drives each episode (`curve_episodes`).

    The pooled `summarise` of the drives (rates = total events / total metres), plus
    collision_rate_se, departure_rate_se: the standard error of the mean of the per-drive
    rates (metrics.mean_and_se; a drive with no distance has no rate and is left out; 0 for a
    single drive); layouts: how many drives. progress(k) after each drive.
    """
    records = drive_episodes(novice, world, episodes, progress)
    per_drive = [events(d, world, config) for d in split_drives(records)]
    return {
        **summarise(records, world, config, episodes),
        "collision_rate_se": _rate_se([s.collision_rate for s in per_drive]),
        "departure_rate_se": _rate_se([s.departure_rate for s in per_drive]),
        "layouts": len(per_drive),
    }


def driving_performance(policy: Any, world: WorldConfig, episodes: Sequence[Episode], config: EvalConfig,
                        progress: Progress | None = None) -> tuple[dict[str, Any], Records]:
    """Table II: `policy` (a novice or an expert, see `drive_episodes`) drives the episodes
    (`final_episodes`: capped so that they total eval.final.samples steps; a drive that reaches
    the end of its road first contributes fewer, `samples` says how many were driven).
    Returns (`summarise` of the drives, the drives)."""
    records = drive_episodes(policy, world, episodes, progress)
    return summarise(records, world, config, episodes), records


def steering_samples(records: Records) -> np.ndarray:
    """The executed steering angles (rad) of every step, in order."""
    return records.executed_action[:, 0].astype(np.float64)


def per_start_steering(records: Records, config: EvalConfig, starts: int) -> list[list[int]]:
    """Per test start j in 0..starts-1: the histogram of its drive's executed steering on eval.steering.bins
    equal bins over ±eval.steering.range (saturated angles clipped into the edge bins), zeros for a start
    with no drive; pooled over starts they give the Bhattacharyya distance's histogram, and resampled the
    bootstrap over starts (hgd.evaluation.stats.nested_bootstrap's statistic)."""
    span = (-config.steering.range, config.steering.range)
    out = [[0] * config.steering.bins for _ in range(starts)]
    for drive in split_drives(records):
        out[int(drive.rollout[0])] = steering_counts(steering_samples(drive), bins=config.steering.bins,
                                                     range=span).tolist()
    return out
