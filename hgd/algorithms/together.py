"""Many drives of the one rollout loop stepped at once (hgd.world.batch.BatchSim).

`drive_together` gives, byte for byte, the Records that hgd.algorithms.rollout.collect gives on
the same episodes (tests/test_batch.py), in a fraction of the time once there are tens of drives
(benchmarks/bench_batch.py): the simulator, the observations and the novice's inference run as
arrays over the running drives. A drive may have a seat beside the novice -- a gate and the expert
it hands control to (a test-time fallback, hgd.evaluation.fallback) -- asked row by row, in collect's
order: the expert acts, the gate observes and decides, the expert hears whether it drove.

Each seat is its own gate and expert, reset at the drive's start as collect resets its one gate and
expert at each rollout: so a gate or expert that carries nothing across rollouts beyond what
reset clears (every gate and expert here) drives as under collect. Episodes are independent: the
label and step budgets of collect on random roads are not this loop's (collect drives those).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from hgd.algorithms.gates import NOVICE_DRIVES, Gate
from hgd.algorithms.records import COLUMNS, Records
from hgd.algorithms.rollout import NAN_ACTION, Episode, Expert, derive_seed, expert_step
from hgd.errors import ConfigError
from hgd.world.batch import BatchSim
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout
from hgd.world.sim import EgoState, WeaveSim

Progress = Callable[[int], None]

# Running drives at or below which the rest go on alone (WeaveSim.resume): a batch step costs about
# what four single steps cost (benchmarks/bench_batch.py), so a few long drives left are faster alone.
ALONE_BELOW = 3
# the columns a part gathers, in its order
_PART = ("rollout", "obs", "novice_action", "doubt", "executed_action", "state", "collision_start", "departure_start",
         "off_road", "distance", "terminated", "truncated", "expert_action", "expert_in_control", "labelled", "takeover",
         "cause", "ideal_action", "safety")


class Seat(NamedTuple):
    """Who sits beside the novice in one drive: the gate and the expert it hands control to (None for
    a gate that never asks one, needs_expert False)."""

    gate: Gate
    expert: Expert | None


def rows_of(novice: Any) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The novice's act_and_doubt for a batch, row i as act_and_doubt(obs[i]): its own
    act_and_doubt_rows (hgd.novice.Ensemble's, bit for bit), else one call per row."""
    rows = getattr(novice, "act_and_doubt_rows", None)
    if callable(rows):
        return rows

    def each(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pairs = [novice.act_and_doubt(o) for o in obs]
        return (np.array([np.asarray(a, dtype=np.float64).reshape(-1) for a, _ in pairs]).reshape(len(obs), -1),
                np.array([float(d) for _, d in pairs]))

    return each


class _Seats:
    """The seats of a batch, asked row by row as collect asks its gate and expert at one step."""

    def __init__(self, seats: Sequence[Seat], episodes: Sequence[Episode], rollouts: Sequence[int]) -> None:
        if len(seats) != len(episodes):
            raise ConfigError(f"drive_together: one seat per episode, got {len(seats)} seats for {len(episodes)} "
                              "episodes")
        for seat in seats:
            if seat.expert is None and getattr(seat.gate, "needs_expert", True):
                raise ConfigError("this gate lets the expert drive or label: an expert is required")
        self.seats = seats
        self.observes = [getattr(s.gate, "observe", None) for s in seats]
        for seat, episode, rollout in zip(seats, episodes, rollouts):  # as collect's _start_rollout
            if seat.expert is not None:
                seat.expert.reset(int(episode.seed))
            seat.gate.reset(derive_seed(0, 0, rollout, 2))

    def decide(self, index: np.ndarray, states: np.ndarray, layouts: Sequence[Layout], obs: np.ndarray,
               novice_action: np.ndarray, doubt: np.ndarray) -> tuple[np.ndarray, ...]:
        """(expert_action (n, 2), expert_in_control, labelled, takeover, cause, ideal_action (n, 2), safety)
        of the rows `index`, each asked as collect asks (hgd.algorithms.rollout.expert_step)."""
        n = index.size
        expert_action, ideal = np.empty((n, 2)), np.empty((n, 2))
        flags = np.zeros((3, n), dtype=bool)
        cause, safety = np.zeros(n, dtype=np.uint8), np.empty(n)
        for r, j in enumerate(index.tolist()):
            gate, expert = self.seats[j]
            state = EgoState(*(float(v) for v in states[r]))
            act, decision = expert_step(expert, gate, self.observes[j], state, layouts[j], obs[r], novice_action[r],
                                        float(doubt[r]))
            expert_action[r], ideal[r] = act, getattr(expert, "ideal_action", NAN_ACTION)
            flags[:, r] = decision.expert_in_control, decision.labelled, decision.takeover
            cause[r], safety[r] = decision.cause, decision.safety
        return (expert_action, *flags, cause, ideal, safety)


def drive_together(novice: Any, world: WorldConfig, episodes: Sequence[Episode], progress: Progress | None = None,
                   alone_below: int = ALONE_BELOW, *, seats: Sequence[Seat] | None = None) -> Records:
    """The novice drives every episode (with seats[j] beside it in drive j, or alone), all stepped at
    once while more than `alone_below` run, the last few then each on a WeaveSim resumed where it
    stands: the Records collect(WeaveSim, expert, gate, novice, seed=0, epoch=0, episodes=episodes)
    returns, byte for byte -- gate and expert being seats[j]'s in drive j, or NoviceOnlyGate and no
    expert without seats. progress(k) after the k-th drive to end."""
    rollouts = list(range(len(episodes)))
    columns = _drive(novice, world, episodes, seats, rollouts, progress, alone_below)
    return _records(columns, np.ones(len(columns["position"]), dtype=bool))


def drive_groups(novice: Any, world: WorldConfig, groups: Sequence[tuple[Sequence[Episode], Sequence[Seat]]],
                 progress: Progress | None = None, alone_below: int = ALONE_BELOW) -> list[Records]:
    """drive_together(novice, world, episodes, seats=seats) of each group (episodes, seats), every
    group's drives stepped at once: one collection's Records per group (its rollouts numbered from 0)."""
    episodes = [e for group, _ in groups for e in group]
    seats = [s for _, group in groups for s in group]
    rollouts = [j for group, _ in groups for j in range(len(group))]
    columns = _drive(novice, world, episodes, seats, rollouts, progress, alone_below)
    bounds = np.cumsum([0, *(len(group) for group, _ in groups)])
    position = columns["position"]
    return [_records(columns, (position >= lo) & (position < hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]


def _records(columns: dict[str, np.ndarray], rows: np.ndarray) -> Records:
    picked = {name: value[rows] for name, value in columns.items() if name != "position"}
    return Records(**picked, epoch=np.zeros(int(rows.sum()), dtype=np.int32))


def _drive(novice: Any, world: WorldConfig, episodes: Sequence[Episode], seats: Sequence[Seat] | None,
           rollouts: Sequence[int], progress: Progress | None, alone_below: int) -> dict[str, np.ndarray]:
    """Every step of every drive as _PART's columns plus position (the drive's place in `episodes`) and
    seed, drive by drive in order, each in step order; rollout is the drive's number in `rollouts`."""
    caps = np.array([math.inf if e.max_steps is None else _cap(e.max_steps) for e in episodes])
    asked = None if seats is None else _Seats(seats, episodes, rollouts)
    sim = BatchSim(world)
    sim.reset([e.layout for e in episodes], [tuple(float(v) for v in e.start) for e in episodes],
              [bool(e.allow_off_road) for e in episodes])
    infer = rows_of(novice)
    parts: list[tuple[np.ndarray, ...]] = []
    ended = [0]

    def report(k: int) -> None:
        for _ in range(k):
            ended[0] += 1
            if progress is not None:
                progress(ended[0])

    while (index := sim.running()).size > alone_below:
        state = sim.states()
        obs = sim.observe(state)
        action, doubt = infer(obs)
        if asked is None:
            n = index.size
            seat = (np.full((n, 2), NAN_ACTION), *np.zeros((3, n), dtype=bool), np.zeros(n, dtype=np.uint8),
                    np.full((n, 2), NAN_ACTION), np.full(n, math.nan))
            executed = action
        else:
            seat = asked.decide(index, state, sim.layouts, obs, action, doubt)
            executed = np.where(seat[1][:, None], seat[0], action)
        step = sim.step(executed)
        parts.append((index, obs, action, doubt, step.executed, state, step.collision_start, step.departure_start,
                      step.off_road, step.distance, step.terminated, step.truncated, *seat))
        sim.stop(index[sim.steps >= caps[index]])
        report(int((~sim.active[index]).sum()))
    for j in sim.running():
        alone = WeaveSim(world=world)
        alone.resume(sim.layouts[j], sim.snapshot(j))
        parts.append(_drive_alone(novice, alone, j, caps[j], None if seats is None else seats[j],
                                  None if asked is None else asked.observes[j]))
        report(1)
    columns = {name: np.concatenate([p[c] for p in parts]) for c, name in enumerate(_PART)}
    order = np.argsort(columns["rollout"], kind="stable")  # drive by drive, each in step order
    columns = {name: value[order] for name, value in columns.items()}
    position = columns.pop("rollout")
    columns["position"] = position
    columns["rollout"] = np.asarray(rollouts, dtype=np.int32)[position]
    columns["seed"] = np.array([int(e.seed) for e in episodes], dtype=np.int64)[position]
    return columns


def _drive_alone(novice: Any, sim: WeaveSim, rollout: int, cap: float, seat: Seat | None,
                 observe: Callable[..., None] | None) -> tuple[np.ndarray, ...]:
    """The rest of a drive on its own simulator, as collect's loop drives it: a part in _PART's order."""
    rows = []
    obs, done = sim.observe(), False
    while not done and sim.steps < cap:
        state = sim.state
        action, doubt = novice.act_and_doubt(obs)
        act, ideal, decision = NAN_ACTION, NAN_ACTION, NOVICE_DRIVES
        if seat is not None:
            act, decision = expert_step(seat.expert, seat.gate, observe, state, sim.layout, obs, action, doubt)
            ideal = getattr(seat.expert, "ideal_action", NAN_ACTION)
        in_control = decision.expert_in_control
        next_obs, _, terminated, truncated, info = sim.step(act if in_control else action)
        rows.append((rollout, obs, np.asarray(action, dtype=np.float64), float(doubt), sim.last_action, state,
                     info["collision_start"], info["departure_start"], info["off_road"], info["distance"],
                     terminated, truncated, act, in_control, decision.labelled, decision.takeover, decision.cause,
                     ideal, decision.safety))
        obs, done = next_obs, terminated or truncated
    empty = [np.empty((0, *COLUMNS[name][1])) for name in _PART]
    return tuple(np.asarray(column) for column in zip(*rows)) if rows else tuple(empty)


def _cap(max_steps: Any) -> int:
    """An episode's step cap, refused as collect refuses it."""
    if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1:
        raise ConfigError(f"an episode's max_steps must be a positive integer or None, got {max_steps!r}")
    return int(max_steps)


__all__ = ["ALONE_BELOW", "Seat", "drive_groups", "drive_together", "rows_of"]
