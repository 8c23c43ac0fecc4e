"""Gymnasium wrappers for driving `hgd/Weave-v0` from other libraries (stable-baselines3, imitation, ...).

ExpertLabels    puts the expert's label for the current state in info["expert_action"] after
                reset and after every step, the expert being pi_H seen through the simulated
                person (hgd.experts.human.SimulatedHuman), told each step whether the action the
                caller passed was its own, as in hgd.algorithms.rollout.collect.
SeededEpisodes  makes unseeded resets (a VecEnv's auto-resets) draw the roads of a given seed:
                reset k uses derive_seed(seed, epoch, k), the road collect(seed=seed, epoch=epoch)
                drives in its rollout k; an explicit reset(seed=s) restarts that sequence from s
                (so a vector env's per-sub-env seeds s + i give each sub-env its own roads).

`ExpertLabels(SeededEpisodes(env, seed=S))` reproduces collect_seed_data(seed=S)'s roads, the
expert's randomness and (driven with the labels) its observations and labels, step for step:

    env = ExpertLabels(SeededEpisodes(gym.make("hgd/Weave-v0"), seed=1))
    obs, info = env.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(env.expert_label)  # or info["expert_action"]
        ...

Both wrappers expose the sim's `state`, `layout`, `world` and `last_action` as attributes (and
so through `env.get_wrapper_attr(...)` from any wrapper above them).

The other way round, AsNovice(policy) turns any `obs -> action` callable (a peer library's
trained policy) into a novice for hgd's evaluation (hgd.evaluation.driving.drive_episodes,
learning_curve_point, driving_performance), with a constant doubt.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hgd.algorithms.rollout import derive_seed
from hgd.errors import ConfigError
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ExpertConfig, ScriptedExpert
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout
from hgd.world.sim import EgoState

#: info keys SeededEpisodes adds on reset: the road's seed and, for a seed it drew, the expert's.
EPISODE_SEED, EXPERT_SEED = "episode_seed", "expert_seed"


class _SimAttributes:
    """The sim's state, layout, world and last action, read through the wrapped env."""

    env: gym.Env

    @property
    def state(self) -> EgoState:
        return self.env.get_wrapper_attr("state")

    @property
    def layout(self) -> Layout:
        return self.env.get_wrapper_attr("layout")

    @property
    def world(self) -> WorldConfig:
        return self.env.get_wrapper_attr("world")

    @property
    def last_action(self) -> tuple[float, float]:
        return self.env.get_wrapper_attr("last_action")


class SeededEpisodes(_SimAttributes, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Reset k (k = 0, 1, ...) without a seed draws road derive_seed(seed, epoch, k).

    An explicit reset(seed=s) passes through unchanged and restarts the sequence from s: the
    j-th unseeded reset after it draws derive_seed(s, epoch, j), j = 1, 2, ... So reset(seed=s)
    then reset() always gives the same two roads (gymnasium's reset determinism, which
    check_env tests), and the sub-envs of a vector env reset with seeds s + i (gymnasium's and
    stable-baselines3's vector envs do so) drive distinct roads on every auto-reset too. info on
    reset gains "episode_seed" (the road's seed: s or the derived one) and, for a derived road,
    "expert_seed" = derive_seed(base, epoch, k, 1), the seed collect gives the expert in that
    rollout (an ExpertLabels above reads it). `resets` counts all resets so far.
    """

    def __init__(self, env: gym.Env, seed: int, epoch: int = 0) -> None:
        for name, value in (("seed", seed), ("epoch", epoch)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ConfigError(f"SeededEpisodes {name} must be a non-negative integer, got {value!r}")
        gym.utils.RecordConstructorArgs.__init__(self, seed=seed, epoch=epoch)  # lets env.spec rebuild it
        gym.Wrapper.__init__(self, env)
        self.base_seed, self.epoch = int(seed), int(epoch)
        self.resets = 0
        self._sequence = (self.base_seed, 0)  # (the seed unseeded resets derive from, the next k)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        expert_seed = None
        if seed is None:
            base, k = self._sequence
            seed = derive_seed(base, self.epoch, k)
            expert_seed = derive_seed(base, self.epoch, k, 1)
            sequence = (base, k + 1)
        else:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ConfigError(f"reset seed must be a non-negative integer or None, got {seed!r}")
            sequence = (int(seed), 1)
        obs, info = self.env.reset(seed=seed, options=options)
        self.resets += 1
        self._sequence = sequence
        info = {**info, EPISODE_SEED: int(seed)}
        if expert_seed is not None:
            info[EXPERT_SEED] = expert_seed
        return obs, info


class ExpertLabels(_SimAttributes, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """info["expert_action"] (float32 (2,)): the expert's label for the current state.

    expert: anything with act(state, layout) -> (steering, speed) and optionally reset(seed) and
    feedback(executed) (a SimulatedHuman built otherwise, a bare ScriptedExpert);
    default: pi_H (ScriptedExpert with `driver`) inside SimulatedHuman with `human` (a HumanConfig;
    default the paper-faithful person), or pi_H alone for human=None. Built from the env's world.

    Per episode the expert is reset with, in order of precedence: reset(options={"expert_seed":
    n}) (taken out of the options before they reach the env), info["expert_seed"] from a
    SeededEpisodes below (collect's expert seed for that road), the explicit reset seed (as the
    evaluation's test drives do), or for an unseeded reset without either, derive_seed(last
    explicit seed, resets since it) (so successive episodes do not repeat the person's noise), the
    base before any explicit seed being the env's own np_random_seed (gymnasium's entropy for an
    unseeded env: the sub-envs of an unseeded vector env do not share one person's noise).

    step(action): the env steps (refusing a bad action before the expert hears of it), the
    expert is told executed = whether `action` (clipped to the action space) equals its last
    label within `tolerance` (absolute, per component), then it labels the new state. So passing the label back every step keeps the
    expert's authority at 1, as under BC; passing other actions (a novice's) lowers it and the
    simulated person over-corrects, as in DAgger (hgd.experts.human). info["expert_in_control"]
    says what the expert was told this step. `expert_label` is the current label as the
    expert's own float64 pair: passing it (rather than the float32 info entry) executes exactly
    what collect would.
    """

    def __init__(self, env: gym.Env, expert: Any = None, human: HumanConfig | None = HumanConfig(), *,
                 driver: ExpertConfig | None = None, tolerance: float = 1e-5) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, expert=expert, human=human, driver=driver, tolerance=tolerance)
        gym.Wrapper.__init__(self, env)
        if not (np.isfinite(tolerance) and tolerance >= 0):
            raise ConfigError(f"ExpertLabels tolerance must be a non-negative number, got {tolerance!r}")
        if expert is None:
            world = self.world
            pi_h = ScriptedExpert(world, driver)
            if human is None:
                expert = pi_h
            elif isinstance(human, HumanConfig):
                expert = SimulatedHuman(pi_h, human, world.dt)
            else:
                raise ConfigError(f"ExpertLabels human must be a HumanConfig or None, got {type(human).__name__}")
        elif not callable(getattr(expert, "act", None)):
            raise ConfigError(f"ExpertLabels expert {type(expert).__name__} has no act(state, layout)")
        self.expert = expert
        self.tolerance = float(tolerance)
        self._label: tuple[float, float] | None = None
        self._base_seed: int | None = None  # the last explicit seed (None: none yet)
        self._unseeded = 0

    @property
    def expert_label(self) -> tuple[float, float]:
        """The expert's label for the current state (call reset first)."""
        if self._label is None:
            raise gym.error.ResetNeeded("ExpertLabels: call reset() before reading expert_label")
        return self._label

    def _labelled(self, info: dict) -> dict:
        steering, speed = self.expert.act(self.state, self.layout)
        self._label = (float(steering), float(speed))
        return {**info, "expert_action": np.array(self._label, dtype=np.float32)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        chosen = None
        if options is not None and "expert_seed" in options:
            options = dict(options)
            chosen = options.pop("expert_seed")
            if isinstance(chosen, bool) or not isinstance(chosen, (int, np.integer)) or chosen < 0:
                raise ConfigError(f"reset option expert_seed must be a non-negative integer, got {chosen!r}")
        obs, info = self.env.reset(seed=seed, options=options)
        if chosen is None:
            chosen = info.get(EXPERT_SEED)
        if seed is not None:
            self._base_seed, self._unseeded = int(seed), 0
        if chosen is None:
            if seed is not None:
                chosen = seed
            else:
                if self._base_seed is None:
                    self._base_seed = self._env_seed()
                self._unseeded += 1
                chosen = derive_seed(self._base_seed, self._unseeded)
        if callable(getattr(self.expert, "reset", None)):
            self.expert.reset(int(chosen))
        return obs, self._labelled(info)

    def _env_seed(self) -> int:
        """The seed of the env's generator (gymnasium's np_random_seed), 0 where it is unknown."""
        seed = getattr(self.env.unwrapped, "np_random_seed", None)
        return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0 else 0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        label = self.expert_label
        # the env first: it refuses a bad action (or a step after the episode's end) before the
        # expert hears of it; the feedback only sets what the expert does at its next label
        obs, reward, terminated, truncated, info = self.env.step(action)
        space = self.action_space
        given = np.asarray(action, dtype=np.float64).reshape(np.shape(label))
        if isinstance(space, gym.spaces.Box):
            given = np.clip(given, space.low, space.high)
        executed = bool(np.all(np.abs(given - np.asarray(label)) <= self.tolerance))
        if callable(getattr(self.expert, "feedback", None)):
            self.expert.feedback(executed)
        return obs, reward, terminated, truncated, {**self._labelled(info), "expert_in_control": executed}


class AsNovice:
    """A novice for hgd's rollout loop and evaluation from an `obs -> action` callable.

    act_and_doubt(obs) returns (policy(obs) as a float64 (2,) array, `doubt`): a policy without
    an ensemble has no doubt of its own, so the doubt is a constant (0 by default), and a gate
    that reads doubt (HG-DAgger's threshold, the risk maps) learns nothing from it.
    """

    def __init__(self, policy: Any, doubt: float = 0.0) -> None:
        if not callable(policy):
            raise ConfigError(f"AsNovice needs a callable obs -> action, got {type(policy).__name__}")
        self.policy, self.doubt = policy, float(doubt)

    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        action = np.asarray(self.policy(obs), dtype=np.float64).reshape(-1)
        if action.shape != (2,):
            raise ValueError(f"the policy must return (steering, speed_command), got shape {action.shape}")
        return action, self.doubt
