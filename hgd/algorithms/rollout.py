"""The one rollout loop every method shares (paper Algorithm 1, inner loops).

Each step: the novice acts and reports its doubt, the expert acts, the gate picks
who is in control, the chosen action is executed, and the step is recorded.

Two optional hooks let a real-time session (hgd.interactive) drive the same loop: on_step
sees each step just before its action is executed (to draw it, pace it, read the person's
input) and may raise SessionEnded to stop; on_rollout_end receives each completed rollout
(to persist it). A collection stopped by SessionEnded returns its completed rollouts only.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

from hgd.algorithms.gates import Decision, Gate
from hgd.algorithms.records import Records
from hgd.errors import ConfigError
from hgd.world.env import WeaveEnv
from hgd.world.layout import Layout

NAN_ACTION = (float("nan"), float("nan"))


class Novice(Protocol):
    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]: ...


class Expert(Protocol):
    """The simulated human (hgd.experts.SimulatedHuman) or a real person's input device."""

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[float, float]: ...

    def feedback(self, executed: bool) -> None: ...


class SessionEnded(Exception):
    """Raised by an on_step hook to stop a collection early (a person quit, their input device
    was lost). collect keeps the completed rollouts and discards the one in progress."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Step(NamedTuple):
    """What on_step sees: the step about to be executed from env.state."""

    env: WeaveEnv
    rollout: int  # index within this collection
    t: int  # step index within the rollout
    decision: Decision
    expert_action: tuple[float, float]
    novice_action: tuple[float, float]
    doubt: float  # the novice's doubt at this state (NaN without a novice)
    labels: int  # labels gathered so far in this collection, before this step
    steps: int  # steps taken so far in this collection, before this step


def derive_seed(*keys: int) -> int:
    """A well-mixed 63-bit seed from integer keys (base seed, epoch, rollout, stream)."""
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(2, dtype=np.uint32).view(np.uint64)[0] >> 1)


def collect(
    env: WeaveEnv,
    expert: Expert,
    gate: Gate,
    novice: Novice | None,
    *,
    labels: int,
    max_steps: int,
    seed: int,
    epoch: int,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[Step], None] | None = None,
    on_rollout_end: Callable[[Records], None] | None = None,
) -> Records:
    """Roll out on fresh random roads until `labels` labels are gathered or `max_steps` steps taken.

    Road j of this collection is drawn from derive_seed(seed, epoch, j), so every
    method sees the same roads in the same epoch. progress(labels, steps) is called
    every 200 steps and at the end. on_step(step) is called before each action is
    executed; if it raises SessionEnded the rollout in progress is discarded and the
    completed ones are returned. on_rollout_end(records) receives each completed rollout
    (ended by the env or by the label/step budget) as soon as it is complete.
    """
    if labels < 0 or max_steps < 0:
        raise ConfigError(f"labels and max_steps must be non-negative, got labels={labels}, max_steps={max_steps}")
    if gate.needs_novice and novice is None:
        raise ConfigError("this method lets the novice drive: a novice is required")
    columns: dict[str, list] = {name: [] for name in (
        "obs expert_action novice_action executed_action expert_in_control labelled takeover doubt "
        "state collision_start departure_start off_road distance epoch rollout seed").split()}
    n_labels = n_steps = rollout = 0
    kept = 0  # rows of the completed rollouts
    ended = False
    while n_labels < labels and n_steps < max_steps:
        road_seed = derive_seed(seed, epoch, rollout)
        obs, _ = env.reset(seed=road_seed)
        expert.reset(derive_seed(seed, epoch, rollout, 1))
        gate.reset(derive_seed(seed, epoch, rollout, 2))
        done = False
        t = 0
        while not done and n_labels < labels and n_steps < max_steps:
            state = env.state
            if novice is not None:
                novice_action, doubt = novice.act_and_doubt(obs)
            else:
                novice_action, doubt = NAN_ACTION, float("nan")
            expert_action = expert.act(state, env.layout)
            decision = gate.decide(state, env.layout)
            if decision.attending:
                expert.feedback(decision.expert_in_control)
            if on_step is not None:
                try:
                    on_step(Step(env, rollout, t, decision, expert_action, novice_action, doubt, n_labels, n_steps))
                except SessionEnded:
                    ended = True
                    break
            chosen = expert_action if decision.expert_in_control else novice_action
            next_obs, _, terminated, truncated, info = env.step(chosen)

            columns["obs"].append(obs)
            columns["expert_action"].append(expert_action)
            columns["novice_action"].append(novice_action)
            columns["executed_action"].append(env.last_action)
            columns["expert_in_control"].append(decision.expert_in_control)
            columns["labelled"].append(decision.labelled)
            columns["takeover"].append(decision.takeover)
            columns["doubt"].append(doubt)
            columns["state"].append(state)
            columns["collision_start"].append(info["collision_start"])
            columns["departure_start"].append(info["departure_start"])
            columns["off_road"].append(info["off_road"])
            columns["distance"].append(info["distance"])
            columns["epoch"].append(epoch)
            columns["rollout"].append(rollout)
            columns["seed"].append(road_seed)

            n_labels += decision.labelled
            n_steps += 1
            t += 1
            obs, done = next_obs, terminated or truncated
            if progress is not None and n_steps % 200 == 0:
                progress(n_labels, n_steps)
        if ended:  # the rollout in progress is incomplete: discard it
            for values in columns.values():
                del values[kept:]
            n_labels, n_steps = int(sum(columns["labelled"])), kept
            break
        start, kept = kept, len(columns["obs"])
        if on_rollout_end is not None:
            on_rollout_end(_records(columns, start, kept))
        rollout += 1
    if progress is not None:
        progress(n_labels, n_steps)
    return _records(columns, 0, len(columns["obs"]))


def _records(columns: dict[str, list], start: int, stop: int) -> Records:
    if stop <= start:
        return Records.empty()
    return Records(**{name: np.asarray(values[start:stop]) for name, values in columns.items()})
