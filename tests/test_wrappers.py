"""hgd.wrappers (ExpertLabels, SeededEpisodes, AsNovice) and hgd.export (to_transitions, to_minari).

The wrapped env must give, driven step by step by a peer library, the very labels the
project's own rollout loop records: the same roads, the same expert randomness and the same
authority effect (tested against collect_seed_data and collect with a coin-flip gate).
"""

from __future__ import annotations

import dataclasses
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hgd  # noqa: F401  (registers hgd/Weave-v0)
from hgd.algorithms.gates import CoinFlipGate
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import collect, derive_seed
from hgd.errors import ConfigError, DataError, HgdError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import curve_episodes, drive_episodes, summarise
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ScriptedExpert
from hgd.export import (
    MissingExtraError,
    minari_episodes,
    to_minari,
    to_transitions,
    trajectory_ends,
    transition_arrays,
)
from hgd.protocol import ExpertSetup, collect_seed_data, make_expert
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim
from hgd.wrappers import AsNovice, ExpertLabels, SeededEpisodes

WORLD = WorldConfig(road_length=150.0)  # a road takes ~315 steps of pi_H
SEED = 3
LABELS = 700  # two whole roads and part of a third


def make_labels_env(seed: int | None = SEED, **kwargs) -> ExpertLabels:
    env = gym.make("hgd/Weave-v0", world=WORLD)
    return ExpertLabels(env if seed is None else SeededEpisodes(env, seed=seed), **kwargs)


@pytest.fixture(scope="module")
def seed_data() -> Records:
    return collect_seed_data(WORLD, ExpertSetup(), LABELS, SEED, max_steps=10_000)


def drive(env: ExpertLabels, rows: int, choose, resets=None) -> tuple[np.ndarray, np.ndarray, list[bool]]:
    """(obs, info labels, executed flags) of `rows` steps' states, resetting at each episode end;
    choose(i, env, info) gives the action in row i; resets(k) the reset kwargs of episode k."""
    kwargs = resets(0) if resets else {}
    obs, info = env.reset(**kwargs)
    observations, labels, executed, episode = [obs], [info["expert_action"]], [], 0
    for i in range(rows - 1):
        obs, _, terminated, truncated, info = env.step(choose(i, env, info))
        executed.append(info["expert_in_control"])
        if terminated or truncated:
            episode += 1
            obs, info = env.reset(**(resets(episode) if resets else {}))
        observations.append(obs)
        labels.append(info["expert_action"])
    return np.array(observations), np.array(labels), executed


# -- the wrappers -----------------------------------------------------------------------------
@pytest.mark.parametrize("seeded", [True, False])
def test_check_env_passes_on_the_wrapped_env(seeded):
    env = make_labels_env(SEED if seeded else None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's advice on the base env's unbounded/asymmetric boxes
        check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=5)
    label = info["expert_action"]
    assert label.dtype == np.float32 and label.shape == (2,) and env.action_space.contains(label)
    _, _, _, _, info = env.step(label)
    assert info["expert_action"].dtype == np.float32 and info["expert_in_control"] is True


@pytest.mark.parametrize("seed", range(10))
def test_check_env_passes_for_every_seed(seed):
    """README's example: reset(seed=123) then reset() must give the same roads whatever came before
    (the unseeded reset once drew road derive_seed(seed, 0, k) with k counting every reset)."""
    env = ExpertLabels(SeededEpisodes(gym.make("hgd/Weave-v0"), seed=seed))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
        check_env(SeededEpisodes(gym.make("hgd/Weave-v0"), seed=seed), skip_render_check=True)
    env.reset()
    env.reset()
    env.reset(seed=123)
    _, info = env.reset()  # after however many resets: the sequence restarts from 123
    assert info["episode_seed"] == derive_seed(123, 0, 1)
    fresh = SeededEpisodes(gym.make("hgd/Weave-v0"), seed=seed + 1)
    fresh.reset(seed=123)
    fresh.reset()
    np.testing.assert_array_equal(env.layout.xs, fresh.layout.xs)


def layouts(venv) -> list[tuple[float, ...]]:
    return [tuple(sub.get_wrapper_attr("layout").xs) for sub in venv.envs]


def test_sub_envs_of_a_vector_env_drive_distinct_roads():
    """gymnasium's vector envs seed sub-env i with seed + i: with SeededEpisodes each sub-env's
    auto-resets then follow its own seed (once all followed the wrapper's one seed)."""
    plain = gym.make_vec("hgd/Weave-v0", num_envs=3, vectorization_mode="sync", world=WORLD)
    for seed in (None, 7):
        plain.reset(seed=seed)
        assert len(set(layouts(plain))) == 3
    venv = gym.make_vec("hgd/Weave-v0", num_envs=3, vectorization_mode="sync", world=WORLD,
                        wrappers=[lambda env: SeededEpisodes(env, seed=SEED), ExpertLabels])
    _, infos = venv.reset(seed=7)
    assert list(infos["episode_seed"]) == [7, 8, 9]
    seen = {i: [layouts(venv)[i]] for i in range(3)}
    while min(sub.get_wrapper_attr("resets") for sub in venv.envs) < 3:
        _, _, _, _, infos = venv.step(infos["expert_action"])
        for i, sub in enumerate(venv.envs):
            if sub.get_wrapper_attr("resets") > len(seen[i]):
                seen[i].append(layouts(venv)[i])
    for i in range(3):  # road j of sub-env i: derive_seed(7 + i, 0, j)
        for j in (1, 2):
            sim = WeaveSim(world=WORLD)
            sim.reset(seed=derive_seed(7 + i, 0, j))
            assert seen[i][j] == tuple(sim.layout.xs)
    assert len({road for roads in seen.values() for road in roads[:3]}) == 9
    persons = gym.make_vec("hgd/Weave-v0", num_envs=3, vectorization_mode="sync", world=WORLD, wrappers=[ExpertLabels])
    persons.reset()  # unseeded: each person's noise follows its own env's entropy, not one shared seed
    assert len({sub.get_wrapper_attr("expert").rng.random() for sub in persons.envs}) == 3


def test_sub_envs_of_stable_baselines3s_make_vec_env_drive_distinct_roads():
    env_util = pytest.importorskip("stable_baselines3.common.env_util")
    venv = env_util.make_vec_env("hgd/Weave-v0", n_envs=3, seed=5, env_kwargs={"world": WORLD},
                                 wrapper_class=SeededEpisodes, wrapper_kwargs={"seed": SEED})
    venv.reset()  # SB3 seeds sub-env i with 5 + i
    for sub in venv.envs:
        sub.reset()  # what its auto-reset does: unseeded
    assert len(set(layouts(venv))) == 3


def test_labels_equal_collect_seed_data_on_the_same_roads(seed_data):
    """Driven with its own labels, ExpertLabels(SeededEpisodes(env, S)) is collect_seed_data(S), row for row."""
    assert len(np.unique(seed_data.rollout)) == 3
    obs, labels, executed = drive(make_labels_env(), len(seed_data), lambda i, env, info: env.expert_label)
    np.testing.assert_array_equal(obs, seed_data.obs)
    np.testing.assert_array_equal(labels, seed_data.expert_action)
    assert all(executed)


def test_float32_labels_from_info_count_as_the_experts_own(seed_data):
    """A peer library sees only info's float32 label: passing it keeps authority 1 (within tolerance)."""
    env = make_labels_env()
    obs, labels, executed = drive(env, len(seed_data), lambda i, env, info: info["expert_action"])
    assert all(executed) and env.expert.authority == 1.0
    np.testing.assert_allclose(labels, seed_data.expert_action, atol=1e-4)
    np.testing.assert_allclose(obs, seed_data.obs, atol=1e-3)


def test_explicit_seeds_and_the_expert_seed_option_give_the_same_labels(seed_data):
    def resets(k):
        return {"seed": derive_seed(SEED, 0, k), "options": {"expert_seed": derive_seed(SEED, 0, k, 1)}}

    obs, labels, _ = drive(make_labels_env(None), len(seed_data), lambda i, env, info: env.expert_label, resets)
    np.testing.assert_array_equal(obs, seed_data.obs)
    np.testing.assert_array_equal(labels, seed_data.expert_action)


class ConstantNovice:
    action = (0.02, 4.0)

    def act_and_doubt(self, obs):
        return self.action, 0.0


def test_the_authority_effect_matches_collect_under_shared_control():
    """Executing the expert's label or another action as a DAgger coin decides: the wrapper tells the
    simulated person the same as collect does, so its over-corrected labels agree exactly."""
    records = collect(WeaveSim(world=WORLD), make_expert(WORLD, ExpertSetup()), CoinFlipGate(0.5), ConstantNovice(),
                      labels=500, max_steps=500, seed=SEED, epoch=2)
    mixed = records.expert_in_control
    assert 0.3 < mixed.mean() < 0.7
    env = ExpertLabels(SeededEpisodes(gym.make("hgd/Weave-v0", world=WORLD), seed=SEED, epoch=2))
    obs, labels, executed = drive(env, len(records),
                                  lambda i, env, info: env.expert_label if mixed[i] else ConstantNovice.action)
    np.testing.assert_array_equal(obs, records.obs)
    np.testing.assert_array_equal(labels, records.expert_action)
    np.testing.assert_array_equal(executed, mixed[:-1])
    assert env.expert.authority < 1.0
    # with full authority the labels differ: the effect is real
    bc_labels = drive(make_labels_env(seed=SEED), 100, lambda i, env, info: env.expert_label)[1]
    assert not np.array_equal(bc_labels, labels[:100])


def test_auto_resets_of_a_vector_env_draw_the_roads_of_the_seed():
    """SyncVectorEnv resets without a seed: episode k's road is derive_seed(seed, 0, k)'s, as collect drives it."""
    venv = gym.vector.SyncVectorEnv([lambda: make_labels_env()])
    inner = venv.envs[0]
    obs, infos = venv.reset()
    starts, layouts, seen = [obs[0]], [inner.get_wrapper_attr("layout").xs.copy()], 1
    while seen < 3:
        obs, _, _, _, infos = venv.step(infos["expert_action"])
        if inner.get_wrapper_attr("resets") > seen:
            seen += 1
            starts.append(obs[0])
            layouts.append(inner.get_wrapper_attr("layout").xs.copy())
    for k in range(3):
        sim = WeaveSim(world=WORLD)
        expected_obs, _ = sim.reset(seed=derive_seed(SEED, 0, k))
        np.testing.assert_array_equal(starts[k], expected_obs)
        np.testing.assert_array_equal(layouts[k], sim.layout.xs)
    assert len({tuple(xs) for xs in layouts}) == 3


def test_seeded_episodes_passes_explicit_seeds_through_and_reports_the_seeds():
    env = SeededEpisodes(gym.make("hgd/Weave-v0", world=WORLD), seed=SEED)
    _, info = env.reset()
    assert info["episode_seed"] == derive_seed(SEED, 0, 0) and info["expert_seed"] == derive_seed(SEED, 0, 0, 1)
    obs, info = env.reset(seed=11)
    assert info["episode_seed"] == 11 and "expert_seed" not in info
    np.testing.assert_array_equal(obs, WeaveSim(world=WORLD).reset(seed=11)[0])
    _, info = env.reset()  # the first unseeded reset after seed 11 restarts the sequence from 11
    assert info["episode_seed"] == derive_seed(11, 0, 1) and info["expert_seed"] == derive_seed(11, 0, 1, 1)
    _, info = env.reset()
    assert info["episode_seed"] == derive_seed(11, 0, 2) and env.resets == 4
    for bad in (-1, 1.5, True, None):
        with pytest.raises(ConfigError, match="seed"):
            SeededEpisodes(gym.make("hgd/Weave-v0", world=WORLD), seed=bad)
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ConfigError, match="reset seed"):
            env.reset(seed=bad)
    assert env.resets == 4  # a refused reset is no reset


def test_state_layout_world_are_reachable_through_any_wrapper():
    env = gym.wrappers.TimeLimit(make_labels_env(), max_episode_steps=50)
    env.reset(seed=4)
    env.step(env.get_wrapper_attr("expert_label"))
    base = env.unwrapped
    assert env.get_wrapper_attr("state") == base.state
    assert env.get_wrapper_attr("layout") is base.layout
    assert env.get_wrapper_attr("world") == WORLD
    assert env.get_wrapper_attr("last_action") == base.last_action
    labels = env.env  # ExpertLabels itself: the attributes collect's Simulator needs
    assert (labels.state, labels.layout, labels.world, labels.last_action) == (
        base.state, base.layout, base.world, base.last_action)


def test_expert_choices_and_refusals(ideal_human):
    pi_h = make_labels_env(human=None)
    assert isinstance(pi_h.expert, ScriptedExpert)
    _, info = pi_h.reset(seed=2)
    np.testing.assert_allclose(info["expert_action"], pi_h.expert.act(pi_h.state, pi_h.layout), atol=1e-6)
    pi_h.step(info["expert_action"])  # a bare pi_H has no reset or feedback: fine
    assert make_labels_env().expert.config == HumanConfig()  # by default the paper-faithful person
    ideal = make_labels_env(human=ideal_human)
    assert isinstance(ideal.expert, SimulatedHuman) and ideal.expert.config.steering_noise == 0
    custom = HumanConfig(steering_noise=0.05)
    assert make_labels_env(human=custom).expert.config is custom
    mine = SimulatedHuman(ScriptedExpert(WORLD), custom, WORLD.dt)
    assert make_labels_env(expert=mine).expert is mine
    with pytest.raises(ConfigError, match="human must be a HumanConfig or None, got str"):
        make_labels_env(human="ideal")  # presets live in conf/expert/, not in hgd
    with pytest.raises(ConfigError, match="act"):
        make_labels_env(expert=object())
    with pytest.raises(ConfigError, match="tolerance"):
        make_labels_env(tolerance=-1.0)
    env = make_labels_env()
    with pytest.raises(gym.error.ResetNeeded):
        env.expert_label
    with pytest.raises(ConfigError, match="expert_seed"):
        env.reset(seed=1, options={"expert_seed": -3})


def test_unseeded_resets_give_the_person_fresh_randomness():
    env = make_labels_env(None)
    env.reset(seed=8)
    first = env.expert.rng.random()
    env.reset(seed=8)
    assert env.expert.rng.random() == first  # an explicit seed: reproducible
    env.reset()
    assert env.expert.rng.random() != first  # an unseeded reset: derive_seed(8, 1), not 8 again


def test_as_novice_lets_the_evaluation_judge_any_callable():
    config = dataclasses.replace(EvalConfig(), curve_starts=2, starts="nominal")
    episodes = curve_episodes(WORLD, config)
    expert = SimulatedHuman(ScriptedExpert(WORLD), HumanConfig(), WORLD.dt)
    straight = AsNovice(lambda obs: np.array([0.0, 4.5]))
    assert straight.act_and_doubt(np.zeros(7))[1] == 0.0
    records = drive_episodes(straight, WORLD, episodes)
    summary = summarise(records, WORLD, config, episodes)
    assert summary["samples"] == len(records) > 0 and np.isfinite(summary["progress"])
    assert np.all(records.doubt == 0.0) and not records.labelled.any()
    reference = summarise(drive_episodes(expert, WORLD, episodes), WORLD, config, episodes)
    assert reference["collisions"] == 0 and summary["collisions"] > 0  # straight ahead hits the cars
    with pytest.raises(ConfigError):
        AsNovice("not callable")
    with pytest.raises(ValueError, match="steering"):
        AsNovice(lambda obs: np.zeros(3)).act_and_doubt(np.zeros(7))


# -- the exporters ----------------------------------------------------------------------------
def test_transition_arrays_follow_the_rollouts(seed_data):
    a = transition_arrays(seed_data)
    n = len(seed_data)
    assert len(a.obs) == len(a.acts) == len(a.next_obs) == len(a.dones) == seed_data.n_labels == n
    np.testing.assert_array_equal(a.acts, seed_data.expert_action)
    last = np.r_[np.flatnonzero(np.diff(seed_data.rollout)), n - 1]
    np.testing.assert_array_equal(np.flatnonzero(a.dones), last)
    inner = np.setdiff1d(np.arange(n), last)
    np.testing.assert_array_equal(a.next_obs[inner], seed_data.obs[inner + 1])
    np.testing.assert_array_equal(a.next_obs[last], seed_data.obs[last])  # not recorded: repeated, flagged
    assert not a.next_obs_known[last].any() and a.next_obs_known[inner].all()
    info = a.infos(seed_data)[5]
    assert info["rollout"] == 0 and info["next_obs_known"] and info["state"].shape == (4,)


def test_transitions_of_partly_labelled_rollouts_use_the_next_step(seed_data):
    """HG-DAgger's D_i: only some rows labelled. A labelled row before an unlabelled one still has
    the next step's obs and is not done; dropping rows (an aggregate D) breaks the trajectory."""
    labelled = np.zeros(len(seed_data), dtype=bool)
    labelled[50:80] = labelled[400:420] = True
    partly = dataclasses.replace(seed_data, labelled=labelled)
    a = transition_arrays(partly)
    assert len(a.obs) == 50 and not a.dones.any()
    np.testing.assert_array_equal(a.next_obs, seed_data.obs[np.r_[51:81, 401:421]])
    kept = partly.labelled_only()  # what aggregate() keeps: two separate runs of one rollout each
    ends = trajectory_ends(kept)
    np.testing.assert_array_equal(np.flatnonzero(ends), [29, 49])
    b = transition_arrays(kept)
    np.testing.assert_array_equal(b.next_obs[:29], seed_data.obs[51:80])
    np.testing.assert_array_equal(b.next_obs[29], seed_data.obs[79])
    assert b.dones[29] and not b.next_obs_known[29]
    everything = transition_arrays(partly, labelled_only=False)
    assert len(everything.obs) == len(seed_data)


def test_transition_arrays_refuse_non_finite_labels(seed_data):
    bad = seed_data.expert_action.copy()
    bad[7] = np.nan
    with pytest.raises(DataError, match="row 7"):
        transition_arrays(dataclasses.replace(seed_data, expert_action=bad))


def test_to_transitions_without_imitation_names_what_to_install(seed_data, monkeypatch):
    # imitation and every submodule an earlier test in this worker imported (docs/peer_*.py's tests)
    for name in ["imitation", *(m for m in sys.modules if m.startswith("imitation."))]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(MissingExtraError, match="imitation") as caught:
        to_transitions(seed_data)
    assert isinstance(caught.value, HgdError) and isinstance(caught.value, ImportError)


def test_to_transitions_with_imitation(seed_data):
    types = pytest.importorskip("imitation.data.types")
    t = to_transitions(seed_data)
    assert isinstance(t, types.Transitions) and len(t) == seed_data.n_labels
    a = transition_arrays(seed_data)
    np.testing.assert_array_equal(t.obs, a.obs)
    np.testing.assert_array_equal(t.next_obs, a.next_obs)
    np.testing.assert_array_equal(t.dones, a.dones)
    assert t.infos[0]["next_obs_known"] is True


def test_to_minari_without_minari_names_the_extra(seed_data, monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)
    with pytest.raises(MissingExtraError, match=r"\.\[peers\]"):
        to_minari(seed_data, "hgd/test-v0", world=WORLD)


def test_minari_episodes_are_the_rollouts(seed_data):
    episodes = minari_episodes(seed_data)
    assert [len(e.actions) for e in episodes] == np.bincount(seed_data.rollout).tolist()
    first = episodes[0]
    t = len(first.actions)
    np.testing.assert_array_equal(first.observations[:t], seed_data.obs[:t])
    np.testing.assert_array_equal(first.observations[t], seed_data.obs[t - 1])
    np.testing.assert_array_equal(first.actions, seed_data.executed_action[:t])
    assert first.truncations[-1] and first.truncations.sum() == 1 and not first.terminations.any()
    assert np.isnan(first.infos["expert_action"][t]).all() and first.infos["labelled"][:t] == [True] * t
    np.testing.assert_allclose(first.rewards, seed_data.distance[:t])  # no collision on pi_H's drive
    expert = minari_episodes(seed_data, actions="expert")[0]
    np.testing.assert_array_equal(expert.actions, seed_data.expert_action[:t])
    with pytest.raises(ConfigError, match="actions"):
        minari_episodes(seed_data, actions="novice")


def test_to_minari_round_trip(seed_data, tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # minari's advice to name an author, a code permalink, ...
        dataset = to_minari(seed_data, "hgd/weave-test-v0", world=WORLD, author="hgd tests")
    loaded = minari.load_dataset("hgd/weave-test-v0")
    assert loaded.total_steps == len(seed_data) and loaded.total_episodes == dataset.total_episodes == 3
    lengths = np.bincount(seed_data.rollout)
    start = 0
    for episode, n in zip(loaded.iterate_episodes(), lengths):
        rows = slice(start, start + n)
        assert episode.observations.shape == (n + 1, 7) and episode.actions.shape == (n, 2)
        np.testing.assert_array_equal(episode.observations[:n], seed_data.obs[rows])
        np.testing.assert_array_equal(episode.actions, seed_data.executed_action[rows])
        np.testing.assert_array_equal(episode.infos["expert_action"][:n], seed_data.expert_action[rows])
        assert episode.truncations[-1] and not episode.infos["next_obs_known"][-1]
        start += n
    env = loaded.recover_environment()
    assert env.unwrapped.world == WORLD
    seed = next(iter(loaded.storage.get_episode_metadata([1])))["seed"]
    np.testing.assert_array_equal(env.reset(seed=seed)[0], seed_data.obs[lengths[0]])
    with pytest.raises(DataError, match="no rows"):
        to_minari(Records.empty(), "hgd/empty-v0", world=WORLD)


def test_the_peer_bc_example_runs(capsys):
    """docs/peer_bc.py end to end on a tiny road (imitation's BC if installed, else its stand-in)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs" / "peer_bc.py"
    spec = importlib.util.spec_from_file_location("peer_bc", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--labels", "300", "--layouts", "1", "--road-length", "150", "--epochs", "1"]) == 0
    out = capsys.readouterr().out
    assert "D_BC: 300 labels" in out and "pi_H (human preset)" in out
