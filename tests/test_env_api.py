"""The calls hgd/Weave-v0 and WeaveSim refuse, one test per class of bad call, on hand-made cases.

Each refusal is an hgd.errors.HgdError naming what is wrong, and leaves the episode as it was.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hgd
from hgd.errors import ActionError, ConfigError, EpisodeError, HgdError
from hgd.world.config import WorldConfig
from hgd.world.env import WeaveEnv
from hgd.world.sim import WeaveSim

START = (10.0, -1.5, 0.0, 4.5)  # right lane, straight, 4.5 m/s


def both(**fields) -> list:
    """A bare WeaveSim and the unwrapped env on the same world."""
    world = WorldConfig(**fields)
    return [WeaveSim(world), gym.make(hgd.ENV_ID, world=world).unwrapped]


@pytest.mark.parametrize("make", [lambda: WeaveSim(), WeaveEnv, lambda: gym.make(hgd.ENV_ID).unwrapped])
def test_step_before_any_reset_is_refused(make):
    target = make()
    with pytest.raises(EpisodeError, match=r"call reset\(\) before the first step"):
        target.step((0.0, 4.5))
    target.reset(seed=0)
    target.step((0.0, 4.5))  # after a reset it steps


@pytest.mark.parametrize("bad", [
    [True, True], (False, 1.0), np.array([True, False]),  # bools are not numbers
    "left", ["0.1", "2"], b"ab", np.array(["0.1", "2"]),  # nor are strings, even numeric ones
    [None, 1.0], [[0.1], [2.0, 3.0]], object(), 5.0, (0.1, 2.0, 3.0), np.zeros(3),  # nor two numbers
])
def test_non_numeric_actions_are_refused(bad):
    for target in both():
        target.reset(options={"ego": START, "obstacles": []})
        before = (target.state, target.steps, target.last_action)
        with pytest.raises(ActionError, match="action must be"):
            target.step(bad)
        assert (target.state, target.steps, target.last_action) == before  # nothing happened
        target.step(np.array([[0.0], [4.5]], dtype=np.float32))  # any shape holding two numbers
        target.step([np.float32(0.0), np.int64(4)])
        assert target.last_action == (0.0, 4.0)


@pytest.mark.parametrize("bad", [True, False, np.bool_(True), 1.5, np.float64(2.0), "3", -1, [3]])
def test_reset_seed_must_be_a_non_negative_integer(bad):
    for target in both():
        with pytest.raises(ConfigError, match=r"reset seed must be a non-negative integer or None, got"):
            target.reset(seed=bad)
    sim, env = both()
    a, b = sim.reset(seed=np.int64(3))[0], env.reset(seed=3)[0]  # a numpy integer is an integer
    assert np.array_equal(a, b)


def test_an_ended_episode_stays_ended_until_reset():
    for target in both(terminate_on_collision=True):
        target.reset(options={"ego": START, "obstacles": [(30.0, 1)]})  # a car ahead in the lane
        terminated = False
        for _ in range(100):
            _, _, terminated, truncated, info = target.step((0.0, 4.5))
            if terminated or truncated:
                break
        assert terminated and info["collision_start"]
        # the car would be through the obstacle a few steps on: terminated never turns False again
        for _ in range(10):
            with pytest.raises(EpisodeError, match=r"the episode has ended \(collision\); call reset\(\)"):
                target.step((0.0, 4.5))
        assert getattr(target, "sim", target).end_reason() == "collision"  # still readable (the person's window reads it)
        target.reset(seed=1)
        target.step((0.0, 4.5))
    for target in both(time_limit=0.5):  # truncation ends the episode as well
        target.reset(options={"ego": START, "obstacles": []})
        flags = [target.step((0.0, 4.5))[3] for _ in range(5)]
        assert flags == [False] * 4 + [True]
        with pytest.raises(EpisodeError, match=r"\(time limit\)"):
            target.step((0.0, 4.5))


@pytest.mark.filterwarnings("ignore:.*render_mode='foo'.*:UserWarning")  # gymnasium's own warning first
def test_bad_render_mode_is_named():
    for make in (lambda: WeaveEnv(render_mode="foo"), lambda: gym.make(hgd.ENV_ID, render_mode="foo")):
        with pytest.raises(ConfigError, match="render_mode must be None or one of human, rgb_array, got 'foo'"):
            make()


def test_every_refusal_is_an_hgd_error():
    assert all(issubclass(e, HgdError) and issubclass(e, ValueError) for e in (ActionError, EpisodeError))
