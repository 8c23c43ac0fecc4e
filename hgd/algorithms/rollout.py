"""The one rollout loop every method shares (paper Algorithm 1, inner loops).

Each step: the novice acts and reports its doubt, the expert acts, the gate picks
who is in control (a gate with observe() is shown the observation, doubt and both actions
first), the chosen action is executed, and the step is recorded.

Two optional hooks let a real-time session (hgd.protocol.person) drive the same loop: on_step
sees each step just before its action is executed (to draw it, pace it, read the person's
input) and may raise SessionEnded to stop; on_rollout_end receives each completed rollout
(to persist it). A collection stopped by SessionEnded returns its completed rollouts only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

from hgd.algorithms.gates import Decision, Gate
from hgd.algorithms.records import Records, RecordsBuilder
from hgd.errors import ConfigError
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout
from hgd.world.sim import EgoState

NAN_ACTION = (float("nan"), float("nan"))


class Simulator(Protocol):
    """What collect drives: an hgd.world.sim.WeaveSim, or the env hgd.world.env.WeaveEnv around one."""

    world: WorldConfig

    @property
    def state(self) -> EgoState: ...

    @property
    def layout(self) -> Layout: ...

    @property
    def last_action(self) -> tuple[float, float]: ...

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]: ...

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]: ...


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

    env: Simulator
    rollout: int  # index within this collection
    t: int  # step index within the rollout
    decision: Decision
    expert_action: tuple[float, float]
    novice_action: tuple[float, float]
    doubt: float  # the novice's doubt at this state (NaN without a novice)
    labels: int  # labels gathered so far in this collection, before this step
    steps: int  # steps taken so far in this collection, before this step


class Episode(NamedTuple):
    """One given drive for collect(episodes=...): the road, the start and a step cap."""

    layout: Layout  # the obstacles
    start: tuple[float, float, float, float]  # the ego's (x, y, theta, speed) at reset
    seed: int  # the road's seed: env.reset(seed=...), expert.reset(...) and the records' seed column
    max_steps: int | None = None  # end the drive after this many steps (None: when the env ends it)
    allow_off_road: bool = False  # a start beyond a road edge is meant (env.reset's allow_off_road option)


def derive_seed(*keys: int) -> int:
    """A well-mixed 63-bit seed from integer keys (base seed, epoch, rollout, stream)."""
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(2, dtype=np.uint32).view(np.uint64)[0] >> 1)


def collect(
    env: Simulator,
    expert: Expert | None,
    gate: Gate,
    novice: Novice | None,
    *,
    labels: int | None = None,
    max_steps: int | None = None,
    seed: int,
    epoch: int,
    episodes: Sequence[Episode] | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[Step], None] | None = None,
    on_rollout_end: Callable[[Records], None] | None = None,
) -> Records:
    """Roll out on fresh random roads until `labels` labels are gathered or `max_steps` steps taken.

    Road j of this collection is drawn from derive_seed(seed, epoch, j), so every
    method sees the same roads in the same epoch. With `episodes`, rollout j drives
    episodes[j] instead: env.reset(seed=e.seed, options={"obstacles": e.layout, "ego": e.start}),
    expert.reset(e.seed) (as a test drive of the expert alone on that road), for at most
    e.max_steps steps; the collection ends after the last episode (or earlier at a label/step
    budget, which is then optional: None is no budget). `expert` may be None for a gate that
    never asks it (needs_expert False, e.g. NoviceOnlyGate): its actions are then recorded as
    NaN. progress(labels, steps) is called
    every 200 steps and at the end. on_step(step) is called before each action is
    executed; if it raises SessionEnded the rollout in progress is discarded and the
    completed ones are returned. on_rollout_end(records) receives each completed rollout
    (ended by the env or by the label/step budget) as soon as it is complete.
    """
    _check_collect(gate, novice, expert, labels, max_steps, episodes)
    observe = getattr(gate, "observe", None)  # a gate that reads the step's doubt and actions (Gate)
    label_budget = math.inf if labels is None else labels
    step_budget = math.inf if max_steps is None else max_steps
    rows = RecordsBuilder()
    n_labels = n_steps = rollout = 0
    kept = 0  # rows of the completed rollouts
    ended = False
    while n_labels < label_budget and n_steps < step_budget and (episodes is None or rollout < len(episodes)):
        obs, road_seed, cap = _start_rollout(env, expert, gate, episodes, seed, epoch, rollout)
        done = False
        t = 0
        while not done and n_labels < label_budget and n_steps < step_budget and t < cap:
            state = env.state
            if novice is not None:
                novice_action, doubt = novice.act_and_doubt(obs)
            else:
                novice_action, doubt = NAN_ACTION, float("nan")
            expert_action, decision = expert_step(expert, gate, observe, state, env.layout, obs, novice_action, doubt)
            ideal = getattr(expert, "ideal_action", NAN_ACTION)
            if on_step is not None:
                try:
                    on_step(Step(env, rollout, t, decision, expert_action, novice_action, doubt, n_labels, n_steps))
                except SessionEnded:
                    ended = True
                    break
            next_obs, _, terminated, truncated, info = env.step(expert_action if decision.expert_in_control
                                                                else novice_action)
            rows.append(obs=obs, expert_action=expert_action, novice_action=novice_action,
                        executed_action=env.last_action, expert_in_control=decision.expert_in_control,
                        labelled=decision.labelled, takeover=decision.takeover, doubt=doubt, state=state,
                        collision_start=info["collision_start"], departure_start=info["departure_start"],
                        off_road=info["off_road"], distance=info["distance"], epoch=epoch, rollout=rollout,
                        seed=road_seed, cause=decision.cause, ideal_action=ideal, safety=decision.safety,
                        terminated=terminated, truncated=truncated)
            n_labels += decision.labelled
            n_steps += 1
            t += 1
            obs, done = next_obs, terminated or truncated
            if progress is not None and n_steps % 200 == 0:
                progress(n_labels, n_steps)
        if ended:  # the rollout in progress is incomplete: discard it
            rows.truncate(kept)
            n_labels, n_steps = rows.labels(), kept
            break
        start, kept = kept, len(rows)
        if on_rollout_end is not None:
            on_rollout_end(rows.records(start, kept))
        rollout += 1
    if progress is not None:
        progress(n_labels, n_steps)
    return rows.records()


def expert_step(expert: Expert | None, gate: Gate, observe: Callable[..., None] | None,
                state: tuple[float, float, float, float], layout: Layout, obs: np.ndarray,
                novice_action: tuple[float, float], doubt: float) -> tuple[tuple[float, float], Decision]:
    """One step's expert command and the gate's decision (a gate with observe() shown the step first),
    the person told whether their command was executed where it is recorded as their label
    (Decision.attending: the one person model of hgd.algorithms.gates)."""
    expert_action = NAN_ACTION if expert is None else expert.act(state, layout)
    if observe is not None:
        observe(obs, novice_action, doubt, expert_action)
    decision = gate.decide(state, layout)
    if decision.attending and expert is not None:
        expert.feedback(decision.expert_in_control)
    return expert_action, decision


def _check_collect(gate: Gate, novice: Novice | None, expert: Expert | None, labels: int | None,
                   max_steps: int | None, episodes: Sequence[Episode] | None) -> None:
    """collect's arguments, refused before any step."""
    if episodes is None and (labels is None or max_steps is None):
        raise ConfigError("collect on random roads needs both budgets, labels and max_steps")
    if (labels is not None and labels < 0) or (max_steps is not None and max_steps < 0):
        raise ConfigError(f"labels and max_steps must be non-negative, got labels={labels}, max_steps={max_steps}")
    if gate.needs_novice and novice is None:
        raise ConfigError("this method lets the novice drive: a novice is required")
    if expert is None and getattr(gate, "needs_expert", True):
        raise ConfigError("this gate lets the expert drive or label: an expert is required")
    for e in episodes if isinstance(episodes, (list, tuple)) else ():  # a lazy sequence is checked as drawn
        if e.max_steps is not None and (isinstance(e.max_steps, bool) or int(e.max_steps) != e.max_steps
                                        or e.max_steps < 1):
            raise ConfigError(f"an episode's max_steps must be a positive integer or None, got {e.max_steps!r}")


def _start_rollout(env: Simulator, expert: Expert | None, gate: Gate, episodes: Sequence[Episode] | None,
                   seed: int, epoch: int, rollout: int) -> tuple[np.ndarray, int, float]:
    """Reset env, expert and gate for rollout `rollout`: on road derive_seed(seed, epoch, rollout), or
    on episodes[rollout]. Returns the first observation, the road's seed and the rollout's step cap."""
    if episodes is None:
        road_seed = derive_seed(seed, epoch, rollout)
        obs, _ = env.reset(seed=road_seed)
        expert_seed, cap = derive_seed(seed, epoch, rollout, 1), math.inf
    else:
        episode = episodes[rollout]
        road_seed = int(episode.seed)
        options = {"obstacles": episode.layout, "ego": tuple(float(v) for v in episode.start)}
        if episode.allow_off_road:
            options["allow_off_road"] = True
        obs, _ = env.reset(seed=road_seed, options=options)
        expert_seed, cap = road_seed, math.inf if episode.max_steps is None else int(episode.max_steps)
    if expert is not None:
        expert.reset(expert_seed)
    gate.reset(derive_seed(seed, epoch, rollout, 2))
    return obs, road_seed, cap
