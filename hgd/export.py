"""Exporters from hgd.algorithms.records.Records to other libraries' dataset types.

to_transitions  imitation's `Transitions` of the labelled rows (for imitation's BC, DAgger, ...)
to_minari       a Minari dataset, one episode per trajectory (for offline RL / IL libraries)

Both need an optional package (`pip install -e '.[peers]'` installs Minari). imitation 1.0.1, its
latest release, pins gymnasium 0.29 while hgd needs gymnasium >= 1.0, so it is not in the extra;
its data types (and its BC, on stable-baselines3 2.9) run on gymnasium 1.x, and scripts/setup.sh
installs both with --no-deps. `transition_arrays` gives the same arrays with numpy alone.
Without the package they raise MissingExtraError naming what to install.

Trajectories. Records hold one row per step and no final next observation. A *trajectory* is
a run of rows of one rollout (same epoch, rollout and seed) in which each row's next row is its
next step; `trajectory_ends` finds where one ends: at a change of rollout, and where the next
row cannot follow (the car's displacement between the two rows' states exceeds the metres
driven in the step: an aggregate D that kept only labelled rows of an HG-DAgger rollout has
such gaps). Within a trajectory next_obs of row t is row t+1's obs. At a trajectory's end the
next observation was not recorded: next_obs repeats the row's own obs, done is True, and
infos["next_obs_known"] is False (everywhere else True). Records as collect returns them (every
step of every rollout: D_BC, a rollout stage's D_i) have one trajectory per rollout.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from hgd.algorithms.records import Records
from hgd.errors import ConfigError, DataError, HgdError

#: What to install for each exporter.
EXTRAS = {"imitation": "pip install --no-deps imitation==1.0.1 (its pin, gymnasium 0.29, is one hgd cannot share; "
                       "its data types run on gymnasium 1.x: bash scripts/setup.sh installs it so)",
          "minari": "pip install -e '.[peers]' (or pip install 'minari[arrow]>=0.4')"}

#: The Records columns that go into each transition's infos (and Minari's step infos).
INFO_COLUMNS = ("state", "executed_action", "novice_action", "expert_in_control", "takeover", "doubt",
                "epoch", "rollout", "seed")


class MissingExtraError(HgdError, ImportError):
    """An exporter's optional package is not installed: the message says what to install."""


def _require(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise MissingExtraError(f"hgd.export needs the optional package {top!r} ({exc}); install it with "
                                f"{EXTRAS[top]}") from None


def trajectory_ends(records: Records) -> np.ndarray:
    """bool (T,): row t is the last row of its trajectory (module docstring).

    Row t+1 follows row t if both belong to one rollout (epoch, rollout, seed) and the car's
    displacement from state[t] to state[t+1] is at most distance[t], the metres driven in step t
    (a step's path is at least as long as its chord; float32 rounding of distance allowed for).
    """
    n = len(records)
    ends = np.ones(n, dtype=bool)
    if n < 2:
        return ends
    same = ((records.epoch[1:] == records.epoch[:-1]) & (records.rollout[1:] == records.rollout[:-1])
            & (records.seed[1:] == records.seed[:-1]))
    moved = np.hypot(*(records.state[1:, :2] - records.state[:-1, :2]).T)
    driven = records.distance[:-1].astype(np.float64)
    ends[:-1] = ~(same & (moved <= driven * (1 + 1e-5) + 1e-6))
    return ends


class TransitionArrays(NamedTuple):
    """The arrays of imitation's Transitions (plus the row each came from), numpy only."""

    obs: np.ndarray  # float32 (N, 7)
    acts: np.ndarray  # float32 (N, 2): the expert's labels
    next_obs: np.ndarray  # float32 (N, 7)
    dones: np.ndarray  # bool (N,): the transition ends a trajectory
    next_obs_known: np.ndarray  # bool (N,): False where next_obs repeats obs (a trajectory's end)
    rows: np.ndarray  # int64 (N,): the records row of each transition

    def infos(self, records: Records) -> np.ndarray:
        """An object array of one dict per transition: INFO_COLUMNS of its row and next_obs_known."""
        columns = {name: getattr(records, name)[self.rows] for name in INFO_COLUMNS}
        out = np.empty(len(self.rows), dtype=object)
        for i in range(len(self.rows)):
            info = {name: (values[i].item() if values.ndim == 1 else values[i]) for name, values in columns.items()}
            info["next_obs_known"] = bool(self.next_obs_known[i])
            out[i] = info
        return out


def transition_arrays(records: Records, labelled_only: bool = True) -> TransitionArrays:
    """(obs, acts, next_obs, dones) of the labelled rows (every row with labelled_only=False).

    acts is the expert's label (expert_action). next_obs and dones follow the trajectories of all
    the rows given, labelled or not (module docstring): an HG-DAgger rollout's last labelled row
    before the hand-back has the next step's obs, not done.
    """
    if not isinstance(records, Records):
        raise DataError(f"transition_arrays needs hgd Records, got {type(records).__name__}")
    ends = trajectory_ends(records)
    n = len(records)
    following = np.minimum(np.arange(n) + 1, max(n - 1, 0))
    nxt = np.where(ends, np.arange(n), following)
    rows = np.flatnonzero(records.labelled) if labelled_only else np.arange(n)
    if labelled_only:
        bad = ~np.isfinite(records.expert_action[rows]).all(axis=1)
        if bad.any():
            raise DataError(f"records: labelled row {int(rows[np.argmax(bad)])} has a non-finite expert_action")
    return TransitionArrays(obs=records.obs[rows], acts=records.expert_action[rows], next_obs=records.obs[nxt[rows]],
                            dones=ends[rows].copy(), next_obs_known=~ends[rows], rows=rows.astype(np.int64))


def to_transitions(records: Records, labelled_only: bool = True) -> Any:
    """imitation.data.types.Transitions of `transition_arrays(records, labelled_only)`, with
    infos (one dict per transition, `TransitionArrays.infos`). Needs imitation (MissingExtraError)."""
    types = _require("imitation.data.types")
    a = transition_arrays(records, labelled_only)
    return types.Transitions(obs=a.obs, acts=a.acts, infos=a.infos(records), next_obs=a.next_obs, dones=a.dones)


class MinariEpisode(NamedTuple):
    """One Minari episode of a trajectory, numpy only: T steps, T + 1 observations."""

    observations: np.ndarray  # float32 (T + 1, 7); the last repeats row T-1's obs (not recorded)
    actions: np.ndarray  # float32 (T, 2)
    rewards: np.ndarray  # float64 (T,): the env's reward, distance - 10 per collision or departure begun
    terminations: np.ndarray  # bool (T,): all False (the records do not say whether the env ended it)
    truncations: np.ndarray  # bool (T,): True at the last step
    infos: dict[str, Any]  # T + 1 entries a key, one per observation (minari_episodes): arrays, lists for scalars
    seed: int  # the road's seed


ACTIONS = ("executed", "expert")


def minari_episodes(records: Records, actions: str = "executed") -> list[MinariEpisode]:
    """The trajectories of `records` (trajectory_ends) as Minari episodes.

    actions: "executed" (what the car executed: the trajectory as driven; the expert's labels are
    in the infos) or "expert" (the labels, e.g. to clone them). infos[t] describes observation t,
    as ExpertLabels' info does: expert_action (its label), labelled, and INFO_COLUMNS of row t;
    for the final observation, which no row describes, the label is NaN, labelled False and the
    other columns repeat row T-1's. next_obs_known is False at the final observation.
    """
    if actions not in ACTIONS:
        raise ConfigError(f"minari actions must be one of {', '.join(ACTIONS)}, got {actions!r}")
    ends = np.flatnonzero(trajectory_ends(records))
    starts = np.concatenate(([0], ends[:-1] + 1)).astype(int)
    action_column = records.executed_action if actions == "executed" else records.expert_action
    reward = (records.distance.astype(np.float64)
              - 10.0 * (records.collision_start.astype(np.float64) + records.departure_start))
    out = []
    for a, b in zip(starts, ends + 1):
        last = np.r_[a:b, b - 1]
        infos = {name: getattr(records, name)[last] for name in INFO_COLUMNS}
        label = records.expert_action[last].copy()
        label[-1] = np.nan
        labelled = records.labelled[last].copy()
        labelled[-1] = False
        known = np.ones(b - a + 1, dtype=bool)
        known[-1] = False
        infos.update(expert_action=label, labelled=labelled, next_obs_known=known)
        # Minari's arrow storage reads 1-D arrays back only from lists (minari 0.5.4)
        infos = {k: v.tolist() if v.ndim == 1 else v for k, v in infos.items()}
        t = b - a
        truncations = np.zeros(t, dtype=bool)
        truncations[-1] = True
        out.append(MinariEpisode(observations=records.obs[last], actions=action_column[a:b], rewards=reward[a:b],
                           terminations=np.zeros(t, dtype=bool), truncations=truncations, infos=infos,
                           seed=int(records.seed[a])))
    return out


def to_minari(records: Records, dataset_id: str, *, world: Any = None, actions: str = "executed",
              data_format: str = "arrow", **metadata: Any) -> Any:
    """A new Minari dataset `dataset_id` (e.g. "hgd/weave-seed-v0", under MINARI_DATASETS_PATH or
    ~/.minari) of `minari_episodes(records, actions)`; returns the MinariDataset.

    world: the WorldConfig (or mapping) the records were driven in (default: WorldConfig()); it goes
    into the dataset's env spec (`hgd/Weave-v0` with world=...), so `recover_environment()` makes
    that env, and reset(seed=episode seed) gives its road. data_format: "arrow" (pyarrow) or
    "hdf5" (h5py). metadata: passed to minari.create_dataset_from_buffers (author,
    algorithm_name, description, ...). Needs minari (MissingExtraError).
    """
    minari = _require("minari")
    EpisodeBuffer = _require("minari.data_collector").EpisodeBuffer
    import gymnasium as gym

    import hgd  # noqa: F401  (registers hgd/Weave-v0)
    from hgd.validate import from_mapping
    from hgd.world.config import WorldConfig
    from hgd.world.env import WeaveEnv

    if len(records) == 0:
        raise DataError("to_minari: the records have no rows")
    world = from_mapping(WorldConfig, world, "world")
    kwargs = {"world": dataclasses.asdict(world)}
    spec = dataclasses.replace(gym.spec("hgd/Weave-v0"), kwargs=kwargs)
    env = WeaveEnv(world=world)
    buffers = [EpisodeBuffer(
        id=i, seed=e.seed, observations=e.observations, actions=e.actions, rewards=e.rewards,
        terminations=e.terminations, truncations=e.truncations, infos=e.infos)
        for i, e in enumerate(minari_episodes(records, actions))]
    extra: Mapping[str, Any] = {"description": f"hgd records ({len(records)} rows), actions={actions}", **metadata}
    return minari.create_dataset_from_buffers(dataset_id, buffers, env=spec, observation_space=env.observation_space,
                                              action_space=env.action_space, data_format=data_format, **extra)
