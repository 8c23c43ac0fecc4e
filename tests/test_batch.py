"""Tests of the drives stepped together (hgd.world.batch.BatchSim, hgd.evaluation.driving.drive_together,
Ensemble.act_and_doubt_rows) against today's one-at-a-time loop (collect on a WeaveSim): every
Records column byte for byte, on hand-built roads that exercise each event rule."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hgd.algorithms.records import COLUMNS, Records
from hgd.algorithms.rollout import Episode
from hgd.errors import ActionError, ConfigError, DataError, EpisodeError
from hgd.evaluation import (
    EvalConfig,
    drive_episodes,
    fixed_episodes,
    learning_curve_point,
    summarise,
)
from hgd.algorithms.together import drive_together
from hgd.novice.ensemble import Ensemble, EnsembleConfig
from hgd.world import Layout, Obstacle, WorldConfig
from hgd.world.batch import BatchSim
from hgd.world.geometry import (
    ego_box_overlaps,
    ego_boxes_overlap,
    slip_angle,
    slip_angles,
)
from hgd.wrappers import AsNovice

WORLD = WorldConfig(road_length=200)


def assert_same(together: Records, alone: Records) -> None:
    """Every column equal byte for byte (NaNs included), and so the file bytes."""
    for name, (dtype, _) in COLUMNS.items():
        a, b = getattr(together, name), getattr(alone, name)
        assert a.dtype == b.dtype == dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), f"column {name} differs"
    assert together.to_bytes() == alone.to_bytes()


def both(policy, world: WorldConfig, episodes: list[Episode]) -> Records:
    """The drives stepped together to the end, with the last ones handed over to WeaveSims (at 3
    and at 1 running), and one at a time (collect): all the same bytes."""
    together = drive_together(policy, world, episodes, alone_below=0)
    alone = drive_episodes(policy, world, episodes, together=False)
    assert_same(together, alone)
    assert_same(drive_episodes(policy, world, episodes), alone)
    assert_same(drive_together(policy, world, episodes, alone_below=1), alone)
    return together


def random_ensemble(activation: str, hidden: tuple[int, ...], members: int, seed: int) -> Ensemble:
    rng = np.random.default_rng(seed)
    sizes = (7, *hidden, 2)
    weights = [rng.normal(scale=0.4, size=(members, a, b)).astype(np.float32) for a, b in zip(sizes[:-1], sizes[1:])]
    biases = [rng.normal(scale=0.4, size=(members, b)).astype(np.float32) for b in sizes[1:]]
    return Ensemble(weights, biases, np.zeros(7), np.full(7, 2.0), np.array([0.0, 6.0]), np.array([0.15, 0.5]),
                    EnsembleConfig(members=members, hidden=hidden, activation=activation))


def steer(steering: float, speed: float) -> AsNovice:
    return AsNovice(lambda obs: (steering, speed), doubt=0.25)


def graze(obs: np.ndarray) -> tuple[float, float]:
    """Bang-bang about the median beside a car in the right lane: contact flickers in and out."""
    return (-0.2 if obs[0] > 0.0 else 0.2, 2.0)


# -- the kernels ------------------------------------------------------------------------------
def test_numpy_sin_and_cos_are_maths_bit_for_bit():
    """BatchSim's physics relies on it (numpy's float64 tan and arctan are not: math's are used)."""
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-4, 4, 20_000), rng.normal(0, 1e-3, 5_000), [0.0, -0.0, math.pi, 1e-300]])
    assert np.cos(x).tobytes() == np.array([math.cos(v) for v in x]).tobytes()
    assert np.sin(x).tobytes() == np.array([math.sin(v) for v in x]).tobytes()


def test_vectorised_box_overlap_is_the_scalar_test():
    rng = np.random.default_rng(1)
    n = 20_000
    x, y, ox = rng.uniform(0, 20, n), rng.uniform(-3, 3, n), rng.uniform(0, 20, n)
    theta, oy = rng.uniform(-math.pi, math.pi, n), rng.choice([-1.5, 1.5], n)
    got = ego_boxes_overlap(x, y, theta, ox, oy, WORLD)
    want = [ego_box_overlaps(*v, WORLD) for v in zip(x, y, theta, ox, oy)]
    assert got.tolist() == want and 0 < got.sum() < n
    steering = rng.uniform(-0.5, 0.5, 1000)
    assert slip_angles(steering, WORLD).tobytes() == np.array([slip_angle(v, WORLD) for v in steering]).tobytes()


@pytest.mark.parametrize("activation, hidden, members", [("relu", (16,), 3), ("tanh", (64, 64), 5), ("relu", (), 4)])
def test_rows_are_act_and_doubt_bit_for_bit(activation, hidden, members):
    novice = random_ensemble(activation, hidden, members, seed=2)
    obs = np.random.default_rng(3).normal(size=(257, 7)).astype(np.float32)
    actions, doubts = novice.act_and_doubt_rows(obs)
    for o, a, d in zip(obs, actions, doubts):
        one_a, one_d = novice.act_and_doubt(o)
        assert a.tobytes() == one_a.tobytes() and d == one_d


def test_rows_of_the_trained_tiny_novice(tiny_novice, tiny_seed_data):
    actions, doubts = tiny_novice.act_and_doubt_rows(tiny_seed_data.obs)
    alone = [tiny_novice.act_and_doubt(o) for o in tiny_seed_data.obs]
    assert actions.tobytes() == np.array([a for a, _ in alone]).tobytes()
    assert doubts.tobytes() == np.array([d for _, d in alone]).tobytes()


def test_rows_refuse_bad_observations(tiny_novice):
    with pytest.raises(DataError, match="shape"):
        tiny_novice.act_and_doubt_rows(np.zeros(7))
    bad = np.zeros((3, 7))
    bad[1, 2] = np.nan
    with pytest.raises(DataError, match="row 1"):
        tiny_novice.act_and_doubt_rows(bad)


def test_batch_and_weavesims_agree_step_for_step(make_sim):
    """Every episode's full state (WeaveSim.snapshot) and observation after every step."""
    layout = Layout([Obstacle(30.0, 1), Obstacle(45.0, 0)], WORLD)
    starts = [(5.0, 1.5, 0.0, 2.0), (5.0, -1.5, 0.1, 4.0), (20.0, 0.0, -0.2, 6.0), (150.0, 1.5, 0.0, 9.0)]
    batch, sims = BatchSim(WORLD), [make_sim(WORLD) for _ in starts]
    batch.reset([layout] * len(starts), starts)
    obs = [sim.reset(options={"obstacles": layout, "ego": start})[0] for sim, start in zip(sims, starts)]
    rng = np.random.default_rng(5)
    while (running := batch.running()).size:
        assert batch.observe().tobytes() == np.array([obs[j] for j in running]).tobytes()
        actions = [graze(obs[j]) if j == 0 else (rng.uniform(-0.6, 0.6), rng.uniform(-1, 11)) for j in running]
        step = batch.step(actions)
        for j, action, ended in zip(running, actions, step.ended):
            obs[j], _, terminated, truncated, _ = sims[j].step(action)
            assert batch.snapshot(j) == sims[j].snapshot() and ended == (terminated or truncated)
    assert batch.collisions.sum() > 0 and batch.departures.sum() > 0


# -- drives: each event rule ----------------------------------------------------------------
def test_a_drive_into_a_car_collides_once():
    episodes = [Episode(Layout([Obstacle(30.0, 0)], WORLD), (5.0, 1.5, 0.0, 4.0), 7)]
    records = both(steer(0.0, 4.0), WORLD, episodes)
    end = records.state[-1, 0] + records.distance[-1]  # the x after the last step (a straight drive)
    assert records.collision_start.sum() == 1 and end >= WORLD.road_length - WORLD.ego_length


def test_grazing_contact_within_the_separation_is_one_collision(make_sim):
    layout = Layout([Obstacle(30.0, 1)], WORLD)
    episodes = [Episode(layout, (5.0, 1.5, 0.0, 2.0), 3, 400), Episode(layout, (12.0, 1.5, 0.0, 2.0), 4, 400)]
    records = both(AsNovice(graze), WORLD, episodes)
    sim, entries, was = make_sim(WORLD), 0, False  # the drive does touch the car again and again
    obs, _ = sim.reset(options={"obstacles": layout, "ego": (5.0, 1.5, 0.0, 2.0)})
    for _ in range(400):
        obs, _, terminated, truncated, info = sim.step(graze(obs))
        entries += info["collision"] and not was
        was = info["collision"]
        if terminated or truncated:
            break
    assert entries > 1 and records.select(records.rollout == 0).collision_start.sum() == sim.collisions == 1


def test_a_drive_off_the_road_departs_and_ends_beyond_the_limit():
    episodes = [Episode(Layout([], WORLD), (5.0, 0.0, 0.0, 4.5), 1), Episode(Layout([], WORLD), (5.0, -1.5, 0.0, 4.5), 2)]
    records = both(steer(0.3, 4.5), WORLD, episodes)
    for j in (0, 1):
        drive = records.select(records.rollout == j)
        assert drive.departure_start.sum() == 1 and drive.off_road[-1]
        assert abs(drive.state[-1, 1]) < WORLD.half_width + WORLD.offroad_limit < abs(drive.state[-1, 1]) + 1.0


def test_drives_to_the_end_of_the_road_and_at_the_time_limit():
    world = dataclasses.replace(WORLD, time_limit=12.0)
    layout = Layout([Obstacle(60.0, 1), Obstacle(120.0, 0)], world)
    episodes = [Episode(layout, (150.0, 1.5, 0.0, 9.0), 5), Episode(layout, (5.0, -1.5, 0.0, 1.0), 6)]
    records = both(steer(0.0, 9.0), world, episodes)
    assert len(records.select(records.rollout == 1)) == 120  # 12 s of 0.1 s steps
    assert len(records.select(records.rollout == 0)) < 120


def test_starts_in_contact_and_off_the_road():
    layout = Layout([Obstacle(8.0, 0)], WORLD)
    episodes = [Episode(layout, (5.0, 1.5, 0.0, 2.0), 1, 30), Episode(layout, (5.0, 3.5, 0.0, 2.0), 2, 30, True)]
    records = both(steer(-0.1, 3.0), WORLD, episodes)
    assert records.departure_start[0] == records.collision_start[0] == False  # noqa: E712 (already in contact)
    assert records.off_road[30] and not records.departure_start[30]  # started off the road


@pytest.mark.parametrize("ending", ["terminate_on_collision", "terminate_on_departure"])
def test_terminating_events(ending):
    world = dataclasses.replace(WORLD, **{ending: True})
    layout = Layout([Obstacle(40.0, 0), Obstacle(40.0, 1)], world)
    episodes = [Episode(layout, (5.0, 1.5, 0.0, 4.0), 1), Episode(layout, (5.0, -1.5, 0.0, 4.0), 2),
                Episode(layout, (5.0, 1.5, 0.0, 4.0), 3, 5)]
    records = both(steer(0.08, 4.0), world, episodes)
    assert len(records.select(records.rollout == 2)) == 5


def test_a_mix_ending_at_different_steps_with_the_trained_novice(tiny_novice, tiny_world):
    episodes = [*fixed_episodes(tiny_world, EvalConfig(), 5, 11, total_samples=900),
                *fixed_episodes(tiny_world, EvalConfig(starts="nominal"), 4, 12)]
    records = both(tiny_novice, tiny_world, episodes)
    lengths = np.bincount(records.rollout).tolist()
    assert max(lengths[:5]) <= 180 and len(set(lengths)) > 4


@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_random_novices_on_random_roads(activation):
    novice = random_ensemble(activation, (32, 32), 5, seed=4)
    world = dataclasses.replace(WORLD, time_limit=40.0)  # a novice that stops ends at 400 steps
    records = both(novice, world, fixed_episodes(world, EvalConfig(), 6, 5))
    assert len(set(np.bincount(records.rollout).tolist())) > 1


def test_summaries_and_progress_are_todays(tiny_novice, tiny_world):
    episodes = fixed_episodes(tiny_world, EvalConfig(), 4, 8)
    calls: list[int] = []
    point = learning_curve_point(tiny_novice, tiny_world, episodes, EvalConfig(), progress=calls.append)
    alone = drive_episodes(tiny_novice, tiny_world, episodes, together=False)
    want = summarise(alone, tiny_world, EvalConfig(), episodes)
    assert {k: point[k] for k in want} == pytest.approx(want, nan_ok=True, rel=0, abs=0)
    assert calls == [1, 2, 3, 4]


# -- errors -------------------------------------------------------------------------------
def test_bad_batches_are_refused():
    sim = BatchSim(WORLD)
    with pytest.raises(ConfigError, match="one start"):
        sim.reset([Layout([], WORLD)], [])
    with pytest.raises(ConfigError, match="episode 1: reset option ego.x"):
        sim.reset([Layout([], WORLD)] * 2, [(5.0, 0.0, 0.0, 1.0), (-5.0, 0.0, 0.0, 1.0)])
    sim.reset([Layout([], WORLD)] * 2, [(5.0, 0.0, 0.0, 1.0)] * 2)
    with pytest.raises(ActionError, match="finite"):
        sim.step([[0.0, 1.0], [np.nan, 1.0]])
    with pytest.raises(ActionError, match="pairs"):
        sim.step([0.0, 1.0])
    with pytest.raises(ActionError, match="real numbers"):
        sim.step(np.ones((2, 2), dtype=bool))
    with pytest.raises(EpisodeError, match="no episode is running"):
        BatchSim(WORLD).step([])
    with pytest.raises(ConfigError, match="max_steps"):
        drive_episodes(steer(0.0, 1.0), WORLD, [Episode(Layout([], WORLD), (5.0, 0.0, 0.0, 1.0), 1, 0)])


def test_a_resumed_weavesim_steps_as_the_original(make_sim):
    layout = Layout([Obstacle(30.0, 1)], WORLD)
    original, copy = make_sim(WORLD), make_sim(WORLD)
    obs, _ = original.reset(options={"obstacles": layout, "ego": (5.0, 1.5, 0.0, 2.0)})
    for _ in range(120):  # into the grazing contact
        obs, *_ = original.step(graze(obs))
    copy.resume(layout, original.snapshot())
    assert copy.snapshot() == original.snapshot()
    for _ in range(60):
        a, b = original.step(graze(obs)), copy.step(graze(obs))
        assert a[0].tobytes() == b[0].tobytes() and a[1:] == b[1:]
        obs = a[0]
    with pytest.raises(ConfigError, match="another world"):
        copy.resume(Layout([], dataclasses.replace(WORLD, ego_length=3.0)), original.snapshot())


# -- drives with a seat beside the novice (the test-time fallback) ------------------------------
@pytest.mark.parametrize("fallback", ["brake", "expert"])
@pytest.mark.parametrize("alone_below", [0, 2])
def test_gated_drives_together_are_collects_records(fallback, alone_below):
    """A doubt-gated fallback (hgd.evaluation.fallback) that engages and hands back during the drives,
    with the simulated person (noise, delay, authority) in the expert's seat: stepped together, each
    group's Records are collect's, byte for byte."""
    from hgd.algorithms.rollout import collect
    from hgd.algorithms.together import drive_groups
    from hgd.evaluation.fallback import FallbackPolicy
    from hgd.experts.human import HumanConfig
    from hgd.world.sim import WeaveSim

    novice = random_ensemble("tanh", (16,), 3, seed=4)
    episodes = fixed_episodes(WORLD, EvalConfig(), 4, seed=2, total_samples=600)
    doubts = novice.act_and_doubt_rows(np.random.default_rng(0).normal(size=(400, 7)).astype(np.float32))[1]
    tau = float(np.median(doubts))
    policies = [FallbackPolicy(novice, fallback, tau, m, person=HumanConfig(), hold_s=0.3) for m in (0.5, 1.0, 3.0)]
    grouped = drive_groups(novice, WORLD, [(episodes, [p.seat(WORLD) for _ in episodes]) for p in policies],
                           alone_below=alone_below)
    engaged = 0
    for policy, together in zip(policies, grouped):
        alone = collect(WeaveSim(world=WORLD), policy.controller(WORLD), policy.gate(WORLD.dt), novice, seed=0,
                        epoch=0, episodes=episodes)
        assert_same(together, alone)
        assert_same(policy.drive(WORLD, episodes), alone)
        engaged += int(alone.takeover.sum())
    assert engaged > 0  # the gate took over somewhere: the seats were exercised
