"""Tests of the driving world hgd/Weave-v0 against hand-computed cases.

Conventions (hgd.world.config): x along the road, y positive to the left, the median at
y = 0, lane centres at +-1.5 m, road edges at +-3 m; default cars are 4 m x 1.5 m; one env
step is 0.1 s of two 0.05 s physics substeps.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hgd
from hgd.errors import ConfigError
from hgd.validate import from_mapping
from hgd.world import Layout, Obstacle, WorldConfig, observe, random_layout
from hgd.world.env import WeaveEnv
from hgd.world.geometry import ego_box_overlaps
from hgd.world.sim import WeaveSim

W = WorldConfig()
H = W.dt / W.substeps  # 0.05 s substep


def place(env: WeaveEnv, ego, obstacles=()):
    return env.reset(options={"ego": ego, "obstacles": list(obstacles)})


def drive(env: WeaveEnv, action, steps: int):
    """Step a constant action; returns the list of (obs, terminated, truncated, info)."""
    out = []
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(action)
        out.append((obs, term, trunc, info))
        if term or trunc:
            break
    return out


# --------------------------------------------------------------------------
# registration and the gymnasium API
# --------------------------------------------------------------------------


def test_import_registers_env_and_make_works():
    assert hgd.ENV_ID == "hgd/Weave-v0"
    assert hgd.ENV_ID in gym.registry
    env = gym.make(hgd.ENV_ID)
    obs, info = env.reset(seed=0)
    assert isinstance(env.unwrapped, WeaveEnv)
    assert obs.shape == (7,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    obs, reward, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == (7,) and isinstance(reward, float)
    assert {"collision", "collision_start", "off_road", "departure_start", "collisions",
            "departures", "departure_time", "distance", "travelled"} <= set(info)
    env.close()


@pytest.mark.filterwarnings("ignore:.*Box.*:UserWarning")
def test_gymnasium_env_checker_passes():
    env = gym.make(hgd.ENV_ID)
    check_env(env.unwrapped)
    env.close()


def test_make_accepts_world_mapping_and_rejects_typos():
    env = gym.make(hgd.ENV_ID, world={"road_length": 500.0}).unwrapped
    assert env.world.road_length == 500.0
    with pytest.raises(ConfigError, match="lane_widht"):
        gym.make(hgd.ENV_ID, world={"lane_widht": 3.0})


# --------------------------------------------------------------------------
# layouts
# --------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(10))
def test_random_layout_spacing_lanes_and_ends(seed):
    layout = random_layout(W, np.random.default_rng(seed))
    xs = np.array(layout.xs)
    lanes = np.array([ob.lane for ob in layout.obstacles])
    assert len(layout) >= 30  # 1 km road, every ~30 m from 40 m to 970 m
    assert xs[0] == W.first_obstacle_x == 40.0
    gaps = np.diff(xs)
    assert np.all(gaps >= W.obstacle_spacing - W.obstacle_jitter)  # 25 m
    assert np.all(gaps <= W.obstacle_spacing + W.obstacle_jitter)  # 35 m
    assert xs[-1] <= W.road_length - W.end_clearance  # 970 m
    assert xs[-1] + W.obstacle_spacing + W.obstacle_jitter > W.road_length - W.end_clearance  # filled to the end
    assert set(lanes.tolist()) == {0, 1}
    assert np.all(np.isin(layout.ys, [1.5, -1.5]))
    assert np.array_equal(np.where(lanes == 0, 1.5, -1.5), np.array(layout.ys))


def test_layout_sorts_and_queries():
    layout = Layout([Obstacle(70.0, 1), Obstacle(30.0, 0), Obstacle(50.0, 1)], W)
    assert layout.xs == [30.0, 50.0, 70.0]
    assert layout.ys == [1.5, -1.5, -1.5]
    assert layout.lane_xs == ([30.0], [50.0, 70.0])
    assert list(layout.indices_near(50.0, 20.0)) == [0, 1, 2]
    assert list(layout.indices_near(50.0, 19.9)) == [1]
    # first_uncleared: the obstacle at 30 (front at 32) is cleared once our rear reaches 32
    assert layout.first_uncleared(31.9) == 0
    assert layout.first_uncleared(32.0) == 1
    np.testing.assert_array_equal(layout.as_array(), [[30, 0], [50, 1], [70, 1]])
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\.lane"):
        Layout([Obstacle(30.0, 2)], W)
    with pytest.raises(ConfigError, match=r"obstacles\[1\]\.x"):
        Layout([Obstacle(30.0, 0), Obstacle(math.nan, 0)], W)


def test_same_seed_same_layout_and_trajectory_bit_for_bit(make_env):
    actions = np.random.default_rng(7).uniform([-0.3, 2.0], [0.3, 6.0], size=(300, 2))

    def rollout():
        env = make_env()
        obs0, _ = env.reset(seed=42)
        trace = [(obs0, env.state)]
        for a in actions:
            obs, reward, term, trunc, info = env.step(a)
            trace.append((obs, env.state, reward, term, trunc, info))
            if term or trunc:  # an ended episode refuses further steps
                break
        return env.layout.as_array(), trace

    layout_a, trace_a = rollout()
    layout_b, trace_b = rollout()
    assert np.array_equal(layout_a, layout_b)
    assert len(trace_a) == len(trace_b)
    for step_a, step_b in zip(trace_a, trace_b):
        assert np.array_equal(step_a[0], step_b[0])  # observation
        assert step_a[1] == step_b[1]  # full state, exact
        assert step_a[2:] == step_b[2:]


def test_different_seeds_different_layouts(make_env):
    env = make_env()
    arrays = []
    for seed in range(5):
        env.reset(seed=seed)
        arrays.append(env.layout.as_array())
    for i in range(len(arrays)):
        for j in range(i + 1, len(arrays)):
            assert arrays[i].shape != arrays[j].shape or not np.array_equal(arrays[i], arrays[j])


def test_reset_seed_start_state(make_env):
    env = make_env()
    lanes = set()
    for seed in range(10):
        env.reset(seed=seed)
        x, y, theta, speed = env.state
        assert (x, theta, speed) == (5.0, 0.0, 4.5)
        assert y in (1.5, -1.5)
        lanes.add(y)
    assert lanes == {1.5, -1.5}
    env.reset(options={"lane": 0})
    assert env.state.y == 1.5
    env.reset(options={"lane": 1})
    assert env.state.y == -1.5


def test_reset_options_place_ego_and_obstacles_exactly(make_env):
    env = make_env()
    obs, info = env.reset(options={"ego": (12.5, -0.7, 0.1, 3.25), "obstacles": [(60.0, 1), (33.0, 0)]})
    assert env.state == (12.5, -0.7, 0.1, 3.25)
    np.testing.assert_array_equal(env.layout.as_array(), [[33.0, 0], [60.0, 1]])
    assert info["collisions"] == 0 and info["departures"] == 0 and info["travelled"] == 0.0
    # a mapping for the ego, Obstacle objects and a ready Layout
    env.reset(options={"ego": {"x": 1.0, "y": 2.0, "theta": -0.2, "speed": 0.0}, "obstacles": [Obstacle(20.0, 1)]})
    assert env.state == (1.0, 2.0, -0.2, 0.0)
    assert env.layout.obstacles == (Obstacle(20.0, 1),)
    layout = Layout([Obstacle(45.0, 0)], env.world)
    env.reset(options={"obstacles": layout})
    assert env.layout is layout


# --------------------------------------------------------------------------
# observation
# --------------------------------------------------------------------------


def test_observation_hand_placed_right_lane(make_env):
    env = make_env()
    obs, _ = place(env, (10.0, -1.5, 0.05, 4.2), [(30.0, 0), (50.0, 1)])
    assert obs.dtype == np.float32 and obs.shape == (7,)
    y, theta, speed, l_left, l_right, d_left, d_right = obs.tolist()
    assert y == -1.5
    assert theta == pytest.approx(0.05, abs=1e-7)
    assert speed == pytest.approx(4.2, abs=1e-6)
    assert (l_left, l_right) == (1.5, 1.5)  # right lane spans y in [-3, 0]
    assert d_left == 30 - 2 - (10 + 2)  # 16: front bumper to the rear bumper of the car at 30
    assert d_right == 50 - 2 - (10 + 2)  # 36


def test_observation_left_lane_signs_and_offsets():
    layout = Layout([], W)
    # left lane (y >= 0): lane spans [0, 3]
    obs = observe(np.array([[0.0, 2.0, -0.1, 5.0]]), layout)[0]
    assert obs[0] == 2.0 and obs[1] == np.float32(-0.1)
    assert (obs[3], obs[4]) == (1.0, 2.0)
    # exactly on the median counts as the left lane
    assert tuple(observe(np.array([[0.0, 0.0, 0.0, 0.0]]), layout)[0][3:5]) == (3.0, 0.0)
    # just right of the median
    obs = observe(np.array([[0.0, -0.5, 0.0, 0.0]]), layout)[0]
    assert tuple(obs[3:5]) == (0.5, 2.5)
    # off the road: one of l_left, l_right is negative
    assert tuple(observe(np.array([[0.0, 3.5, 0.0, 0.0]]), layout)[0][3:5]) == (-0.5, 3.5)
    assert tuple(observe(np.array([[0.0, -3.5, 0.0, 0.0]]), layout)[0][3:5]) == (3.5, -0.5)


def test_observation_nothing_ahead_reads_sensor_range(make_env):
    env = make_env()
    obs, _ = place(env, (10.0, 1.5, 0.0, 4.5), [])
    assert obs[5] == obs[6] == W.sensor_range == 50.0
    # an obstacle beyond the sensor range reads as sensor_range, one inside reads its gap
    obs, _ = place(env, (10.0, 1.5, 0.0, 4.5), [(100.0, 0), (60.0, 1)])
    assert obs[5] == 50.0
    assert obs[6] == 60 - 2 - 12  # 46
    # obstacles behind us do not count
    obs, _ = place(env, (100.0, 1.5, 0.0, 4.5), [(50.0, 0), (60.0, 1)])
    assert obs[5] == obs[6] == 50.0


def test_observation_alongside_reads_negative_gap():
    layout = Layout([Obstacle(30.0, 0), Obstacle(70.0, 0)], W)
    # ego centred on the obstacle: gap = 28 - 32 = -4
    assert observe(np.array([[30.0, 1.5, 0.0, 4.5]]), layout)[0][5] == -4.0
    # rear 1 cm short of the obstacle's front (32): still alongside, gap ~ -8
    assert observe(np.array([[33.99, 1.5, 0.0, 4.5]]), layout)[0][5] == pytest.approx(28 - 35.99, abs=1e-5)
    # rear exactly at its front: cleared, the next one (70) leads: 68 - 36 = 32
    assert observe(np.array([[34.0, 1.5, 0.0, 4.5]]), layout)[0][5] == 32.0
    # batched call matches single calls
    states = np.array([[30.0, 1.5, 0.0, 4.5], [34.0, 1.5, 0.0, 4.5], [10.0, -1.5, 0.0, 1.0]])
    batch = observe(states, layout)
    assert batch.shape == (3, 7) and batch.dtype == np.float32
    for i in range(3):
        assert np.array_equal(batch[i], observe(states[i], layout)[0])


def test_env_observation_matches_state(make_env):
    env = make_env()
    env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step((0.1, 5.0))
        assert np.array_equal(obs, observe(np.asarray(env.state), env.layout)[0])


# --------------------------------------------------------------------------
# collisions
# --------------------------------------------------------------------------


def test_ego_box_overlaps_axis_aligned():
    # two 4 x 1.5 boxes side by side in x: touching at |dx| = 4 is not an overlap
    assert ego_box_overlaps(0.0, 0.0, 0.0, 3.999, 0.0, W)
    assert not ego_box_overlaps(0.0, 0.0, 0.0, 4.0, 0.0, W)
    assert ego_box_overlaps(0.0, 0.0, 0.0, 0.0, 1.499, W)
    assert not ego_box_overlaps(0.0, 0.0, 0.0, 0.0, 1.5, W)
    assert not ego_box_overlaps(0.0, 0.0, 0.0, 10.0, 0.0, W)


def test_ego_box_overlaps_rotated_corner():
    # ego at 45 deg: its corner (hl, -hw) sits at x = (2 + 0.75) / sqrt2 = 1.9445, y = (2 - 0.75) / sqrt2 = 0.8839.
    # An obstacle whose left face (ox - 2) is at that x and whose y-span holds 0.8839 touches it.
    theta = math.pi / 4
    corner_x = (2.0 + 0.75) / math.sqrt(2)
    assert ego_box_overlaps(0.0, 0.0, theta, corner_x + 2.0 - 1e-6, 0.5, W)
    assert not ego_box_overlaps(0.0, 0.0, theta, corner_x + 2.0 + 1e-6, 0.5, W)


def test_ego_box_overlaps_rotated_face_needs_ego_axes():
    # ego at 45 deg; the obstacle's lower-left corner P lies on the ego's forward axis at distance 2 + d.
    # The world-axis extents overlap (P.x = 1.414 < 1.9445), so only the ego's own axis separates them.
    theta = math.pi / 4
    for d, expected in ((1e-6, False), (-1e-6, True), (0.3, False), (-0.3, True)):
        p = (2.0 + d) / math.sqrt(2)
        ox, oy = p + 2.0, p + 0.75
        assert ego_box_overlaps(0.0, 0.0, theta, ox, oy, W) is expected, d


def test_layout_overlapping_is_the_box_test_over_nearby_obstacles():
    layout = Layout([Obstacle(30.0, 1), Obstacle(50.0, 0), Obstacle(53.0, 0)], W)
    assert layout.overlapping(30.0, -1.5, 0.0) == 0
    assert layout.overlapping(26.001, -1.5, 0.0) == 0  # |dx| < 4: overlap
    assert layout.overlapping(26.0, -1.5, 0.0) == -1  # touching faces are no overlap
    assert layout.overlapping(30.0, 1.5, 0.0) == -1  # alongside in the other lane
    assert layout.overlapping(51.5, 1.5, 0.0) == 1  # overlaps both: the first by x
    assert layout.overlapping(100.0, 0.0, 0.0) == -1
    assert Layout([], W).overlapping(0.0, 0.0, 0.0) == -1
    rng = np.random.default_rng(0)
    for x, y, theta in zip(rng.uniform(20, 60, 500), rng.uniform(-3, 3, 500), rng.uniform(-1.6, 1.6, 500)):
        hits = [i for i, (ox, oy) in enumerate(zip(layout.xs, layout.ys)) if ego_box_overlaps(x, y, theta, ox, oy, W)]
        assert layout.overlapping(x, y, theta) == (hits[0] if hits else -1)


def test_collision_driving_through_an_obstacle(make_env):
    # ego at x=10 in the right lane, obstacle at x=30 in the same lane, straight at 4.5 m/s:
    # x after n substeps = 10 + 0.225 n; contact while |30 - x| < 4, i.e. substeps 72..106,
    # i.e. env steps 36..53 (step k holds substeps 2k-1 and 2k).
    env = make_env()
    place(env, (10.0, -1.5, 0.0, 4.5), [(30.0, 1)])
    trace = drive(env, (0.0, 4.5), 70)
    assert len(trace) == 70 and not any(term or trunc for _, term, trunc, _ in trace)
    contact = [k for k, (_, _, _, info) in enumerate(trace, 1) if info["collision"]]
    starts = [k for k, (_, _, _, info) in enumerate(trace, 1) if info["collision_start"]]
    assert contact == list(range(36, 54))
    assert starts == [36]
    assert [info["collisions"] for *_, info in trace][34:37] == [0, 1, 1]
    assert trace[-1][3]["collisions"] == 1
    assert env.state.x == pytest.approx(10 + 70 * 0.45)  # the physics does not stop the car
    # reward: progress minus 10 at the collision start
    env2 = make_env()
    place(env2, (10.0, -1.5, 0.0, 4.5), [(30.0, 1)])
    rewards = [env2.step((0.0, 4.5))[1] for _ in range(36)]
    assert rewards[-1] == pytest.approx(0.45 - 10.0)
    assert rewards[0] == pytest.approx(0.45)


def test_passing_in_the_other_lane_with_clearance_is_no_collision(make_env):
    env = make_env()
    place(env, (10.0, -1.5, 0.0, 4.5), [(30.0, 0), (60.0, 0)])
    trace = drive(env, (0.0, 4.5), 150)
    assert not any(info["collision"] for *_, info in trace)
    assert trace[-1][3]["collisions"] == 0
    # 5 cm of lateral clearance (|dy| = 1.55 > 0.75 + 0.75) is no collision; 5 cm of overlap is one
    place(env, (10.0, -0.05, 0.0, 4.5), [(30.0, 0)])
    assert drive(env, (0.0, 4.5), 100)[-1][3]["collisions"] == 0
    place(env, (10.0, 0.05, 0.0, 4.5), [(30.0, 0)])
    assert drive(env, (0.0, 4.5), 100)[-1][3]["collisions"] == 1


def test_terminate_on_collision(make_env):
    env = make_env()
    place(env, (10.0, -1.5, 0.0, 4.5), [(30.0, 1)])
    trace = drive(env, (0.0, 4.5), 100)
    assert len(trace) == 100 and not trace[-1][1]  # default: not terminated
    env = make_env(terminate_on_collision=True)
    place(env, (10.0, -1.5, 0.0, 4.5), [(30.0, 1)])
    trace = drive(env, (0.0, 4.5), 100)
    assert len(trace) == 36 and trace[-1][1] and trace[-1][3]["collision_start"]


def test_start_in_contact_is_not_counted_as_new_collision(make_env):
    env = make_env()
    place(env, (30.0, -1.5, 0.0, 4.5), [(30.0, 1)])
    trace = drive(env, (0.0, 4.5), 30)
    assert trace[0][3]["collision"] and not trace[0][3]["collision_start"]
    assert trace[-1][3]["collisions"] == 0


# --------------------------------------------------------------------------
# departures
# --------------------------------------------------------------------------


def test_departure_counted_once_with_departure_time(make_env):
    # straight out at theta = 0.1 from y = 2.5: y after n substeps = 2.5 + n * 4.5 sin(0.1) * 0.05.
    # Off the road (y > 3) from substep 23 (step 12); beyond 3 + offroad_limit 5 = 8 at substep 245 (step 123).
    env = make_env()
    place(env, (10.0, 2.5, 0.1, 4.5), [])
    trace = drive(env, (0.0, 4.5), 500)
    assert len(trace) == 123
    assert trace[-1][1] and not trace[-1][2]  # terminated: the car is gone
    assert not any(term for _, term, _, _ in trace[:-1])  # not at the departure itself
    starts = [k for k, (*_, info) in enumerate(trace, 1) if info["departure_start"]]
    assert starts == [12]
    assert [info["off_road"] for *_, info in trace] == [False] * 11 + [True] * 112
    info = trace[-1][3]
    assert info["departures"] == 1
    # time off the road, analytically: 12.3 s - t*, t* = 0.5 / (4.5 sin 0.1); within one substep
    t_cross = (W.half_width - 2.5) / (4.5 * math.sin(0.1))
    assert abs(info["departure_time"] - (123 * 0.1 - t_cross)) <= H + 1e-9
    assert info["departure_time"] == pytest.approx(224 * H)  # substeps 23..246


def test_departure_and_return_counts_twice(make_env):
    # constant right steering from near the left edge, heading out: leaves left, comes back,
    # crosses the road on its circle (radius ~8.7 m) and leaves on the right
    env = make_env()
    place(env, (10.0, 2.7, 0.5, 4.5), [])
    trace = drive(env, (-0.3, 4.5), 500)
    starts = [k for k, (*_, info) in enumerate(trace, 1) if info["departure_start"]]
    ys = []
    env2 = make_env()
    place(env2, (10.0, 2.7, 0.5, 4.5), [])
    for _ in range(len(trace)):
        env2.step((-0.3, 4.5))
        ys.append(env2.state.y)
    assert len(starts) == 2
    assert ys[starts[0] - 1] > 3.0 and ys[starts[1] - 1] < -3.0
    assert min(ys[starts[0] - 1:starts[1] - 1]) < 3.0  # back on the road in between
    info = trace[-1][3]
    assert info["departures"] == 2 and trace[-1][1]
    # departure_time counts substeps off the road: compare with the step samples (within a step)
    off_steps = sum(abs(y) > 3.0 for y in ys)
    assert abs(info["departure_time"] - off_steps * 0.1) <= 2 * 0.1


def test_terminate_on_departure(make_env):
    env = make_env(terminate_on_departure=True)
    place(env, (10.0, 2.5, 0.1, 4.5), [])
    trace = drive(env, (0.0, 4.5), 500)
    assert len(trace) == 12 and trace[-1][1] and trace[-1][3]["departure_start"]


# --------------------------------------------------------------------------
# distance, time limit, road end
# --------------------------------------------------------------------------


def test_travelled_is_speed_times_time(make_env):
    env = make_env()
    place(env, (10.0, -1.5, 0.0, 4.5), [])
    trace = drive(env, (0.0, 4.5), 100)
    assert all(info["distance"] == pytest.approx(0.45) for *_, info in trace)
    assert trace[-1][3]["travelled"] == pytest.approx(4.5 * 10.0)
    assert env.state.x == pytest.approx(10.0 + 45.0)
    # accelerating from rest (straight): travelled equals the distance covered along x
    place(env, (10.0, -1.5, 0.0, 0.0), [])
    info = drive(env, (0.0, 8.0), 50)[-1][3]
    assert info["travelled"] == pytest.approx(env.state.x - 10.0, rel=1e-12)
    assert 0 < info["travelled"] < 8.0 * 5.0


def test_speed_controller_limits_acceleration(make_env):
    env = make_env()
    place(env, (10.0, -1.5, 0.0, 0.0), [])
    env.step((0.0, 10.0))  # gain 2 * 10 = 20 m/s^2, clipped to 3: two substeps of 0.05 s -> 0.3 m/s
    assert env.state.speed == pytest.approx(0.3)
    place(env, (10.0, -1.5, 0.0, 10.0), [])
    env.step((0.0, 0.0))  # braking clipped at 6 m/s^2 -> 10 - 0.6
    assert env.state.speed == pytest.approx(9.4)


def test_time_limit_truncates(make_env):
    env = make_env(time_limit=1.0)
    place(env, (10.0, -1.5, 0.0, 4.5), [])
    trace = drive(env, (0.0, 4.5), 50)
    assert len(trace) == 10
    assert [trunc for _, _, trunc, _ in trace] == [False] * 9 + [True]
    assert not trace[-1][1]


def test_road_end_terminates(make_env):
    # road 100 m, episode ends once x >= 100 - ego_length = 96; at 10 m/s from 80.25 that is step 16
    env = make_env(road_length=100.0)
    place(env, (80.25, -1.5, 0.0, 10.0), [])
    trace = drive(env, (0.0, 10.0), 50)
    assert len(trace) == 16
    assert trace[-1][1] and not trace[-1][2]
    assert env.state.x == pytest.approx(96.25)


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"lane_width": 0}, "lane_width"),
        ({"lane_width": math.nan}, "lane_width"),
        ({"road_length": -5.0}, "road_length"),
        ({"obstacle_spacing": 6.0, "obstacle_jitter": 0.0}, "obstacle_spacing"),  # 6 m < 4 m + 4 m
        ({"obstacle_jitter": -1.0}, "obstacle_jitter"),
        ({"obstacle_width": 3.5}, "obstacle_width"),
        ({"initial_speed": 20.0}, "initial_speed"),
        ({"max_steering": 2.0}, "max_steering"),
        ({"simulation_frequency": 15.0}, "simulation_frequency"),
        ({"ego_start_x": 2000.0}, "ego_start_x"),
    ],
)
def test_bad_world_config_names_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        WorldConfig(**kwargs)


def test_a_world_whose_cars_leave_no_passable_gap_is_refused():
    """Cars 1.6 m wide on 1.6 m lanes: between two cars in the two lanes the 1.6 m ego moves 1.6 m
    sideways. At the steering limit 0.5 rad its centre turns on R = 1.4 / sin(atan(1.4 tan 0.5 / 2.65))
    = 5.05 m, and an S of two arcs covers 2R (1 - sqrt(1 - (s / 2R)^2)) sideways in s metres: 0.83 m in
    the s = 10 - 0 - 3 - 3 = 4 m between cars 10 m apart, 1.74 m in the 7 m between cars 13 m apart."""
    narrow = {"lane_width": 1.6, "ego_width": 1.6, "obstacle_width": 1.6, "obstacle_jitter": 0.0,
              "obstacle_length": 3.0, "ego_length": 3.0}
    radius = 1.4 / math.sin(math.atan(1.4 * math.tan(0.5) / 2.65))
    assert 2 * radius * (1 - math.sqrt(1 - (4 / (2 * radius)) ** 2)) == pytest.approx(0.826, abs=1e-3)
    with pytest.raises(ConfigError, match=r"no passable gap.*1\.6 m sideways.*within 4 m.*at most 0\.826 m"):
        WorldConfig(**narrow, obstacle_spacing=10.0)
    WorldConfig(**narrow, obstacle_spacing=13.0)  # 1.74 m > 1.6 m: passable
    WorldConfig(lane_width=3.5, obstacle_spacing=8.0, obstacle_jitter=0.0)  # no sideways move needed at all


def test_config_error_is_value_error_and_from_mapping_names_typo():
    with pytest.raises(ValueError, match="lane_widht"):
        from_mapping(WorldConfig, {"lane_widht": 3}, "world")
    assert from_mapping(WorldConfig, {"lane_width": 3.5}, "world").lane_width == 3.5
    assert from_mapping(WorldConfig, None, "world") == WorldConfig()
    with pytest.raises(ConfigError, match="world"):
        from_mapping(WorldConfig, [("lane_width", 3)], "world")


@pytest.mark.parametrize("bad", [(math.nan, 4.5), (0.0, math.inf), (0.0, -math.inf)])
def test_non_finite_action_raises(bad, make_env):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)


def test_malformed_action_raises(make_env):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step((0.1, 2.0, 3.0))
    with pytest.raises(ValueError, match="action"):
        env.step("left")


def test_out_of_range_action_is_clipped(make_env):
    env_a, env_b = make_env(), make_env()
    for env in (env_a, env_b):
        place(env, (10.0, -1.5, 0.0, 4.5), [])
    for _ in range(10):
        env_a.step((5.0, 100.0))
        env_b.step((W.max_steering, W.max_speed))
        assert env_a.state == env_b.state
        assert env_a.last_action == (0.5, 10.0)
    for _ in range(10):
        env_a.step(np.array([-5.0, -3.0]))
        env_b.step([-W.max_steering, 0.0])
        assert env_a.state == env_b.state


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"eog": (0.0, 0.0, 0.0, 1.0)}, "eog"),
        ({"obstacle": []}, "obstacle"),
        ({"lane": 2}, "lane"),
        ({"ego": {"x": 0.0, "y": 0.0, "theta": 0.0, "sped": 1.0}}, "speed"),
        ({"ego": {"x": 0.0, "y": 0.0, "theta": 0.0, "speed": 1.0, "thetaa": 0.0}}, "thetaa"),
        ({"ego": (0.0, 0.0, 0.0)}, "ego"),
        ({"ego": (0.0, math.nan, 0.0, 1.0)}, "ego"),
        ({"ego": (0.0, 0.0, 0.0, -1.0)}, "speed"),
        ({"obstacles": [(30.0, 5)]}, "lane"),
    ],
)
def test_bad_reset_options_name_the_field(options, field, make_env):
    env = make_env()
    with pytest.raises(ConfigError, match=field):
        env.reset(options=options)


# --------------------------------------------------------------------------
# the bare simulator (no gymnasium, no highway-env)
# --------------------------------------------------------------------------


def test_sim_and_env_are_the_same_world_bit_for_bit(make_env):
    world = WorldConfig(road_length=300.0)
    env, sim = make_env(road_length=300.0), WeaveSim(world)
    actions = np.random.default_rng(3).uniform([-0.5, 0.0], [0.5, 9.0], size=(250, 2))
    resets = [{"seed": 5}, {}, {"seed": 2**40}, {"options": {"lane": 1}},
              {"options": {"ego": (20.0, 0.5, 0.2, 3.0), "obstacles": [(40.0, 0), (45.0, 1)]}}]
    for kwargs in resets:
        a, b = env.reset(**kwargs), sim.reset(**kwargs)
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
        assert np.array_equal(env.layout.as_array(), sim.layout.as_array()) and env.state == sim.state
        for action in actions:
            a, b = env.step(action), sim.step(action)
            assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]
            assert env.state == sim.state and env.last_action == sim.last_action
            if a[2] or a[3]:
                break
        assert (env.sim.collisions, env.sim.departure_time) == (sim.collisions, sim.departure_time)


def test_sim_generator_is_gymnasiums():
    from gymnasium.utils import seeding

    for seed in (0, 7, 2**62):
        sim = WeaveSim(W)
        sim.reset(seed=seed)
        rng, _ = seeding.np_random(seed)
        assert np.array_equal(sim.layout.as_array(), random_layout(W, rng).as_array())
        assert sim.state.y == W.lane_center(int(rng.integers(2)))
        assert sim.np_random.bit_generator.state == rng.bit_generator.state
    with pytest.raises(ConfigError, match="seed"):
        WeaveSim(W).reset(seed=-1)
    with pytest.raises(ConfigError, match="seed"):
        WeaveSim(W).reset(seed=1.5)


def test_rollout_loop_and_protocol_import_no_highway_env():
    import subprocess
    import sys

    code = ("import sys, hgd.world, hgd.algorithms.rollout, hgd.protocol; "
            "print(sorted(m for m in ('highway_env', 'pandas', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# --------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------


def test_rgb_array_render_headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make(hgd.ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[:2] == (220, 1000)  # (screen_height, screen_width)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 2  # road, lane lines, cars: not a blank frame
    for _ in range(20):
        env.step((0.3, 6.0))
    assert not np.array_equal(env.render(), frame)
    env.reset(seed=1)  # a new road re-builds the scene
    assert env.render().shape == frame.shape
    env.close()


def test_render_without_mode_returns_none(make_env):
    env = make_env()
    env.reset(seed=0)
    assert env.render() is None


def test_end_reason_names_what_ends_the_episode():
    def drive(world: WorldConfig, obstacles, start, action=(0.0, 5.0)) -> tuple[str | None, int]:
        sim = WeaveSim(world)
        sim.reset(options={"obstacles": obstacles, "ego": start})
        assert sim.end_reason() is None
        for k in range(1, 10_000):
            _, _, terminated, truncated, _ = sim.step(action)
            if terminated or truncated:
                return sim.end_reason(), k
        raise AssertionError("the episode did not end")

    w = WorldConfig(road_length=100.0, time_limit=60.0)
    # 5 m/s from x = 40: the end of the road (x >= 100 - ego_length = 96) after 56 m, 112 steps of 0.1 s
    assert drive(w, [], (40.0, 1.5, 0.0, 5.0)) == ("end of road", 112)
    assert drive(WorldConfig(road_length=100.0, time_limit=3.0), [], (40.0, 1.5, 0.0, 5.0)) == ("time limit", 30)
    # a car 14.2 m ahead (centres) in the lane: contact ends the episode only with terminate_on_collision
    ahead = [(54.2, 0)]
    assert drive(w, ahead, (40.0, w.lane_center(0), 0.0, 5.0))[0] == "end of road"
    hit = WorldConfig(road_length=100.0, time_limit=60.0, terminate_on_collision=True)
    # the boxes meet after 14.2 - (4 + 4) / 2 = 10.2 m: in step 21 at 0.5 m a step
    assert drive(hit, ahead, (40.0, w.lane_center(0), 0.0, 5.0)) == ("collision", 21)
    # heading 0.5 rad off the road: beyond the edge, then past offroad_limit
    assert drive(w, [], (40.0, 1.5, 0.5, 5.0))[0] == "off road"
    off = WorldConfig(road_length=100.0, time_limit=60.0, terminate_on_departure=True)
    assert drive(off, [], (40.0, 1.5, 0.5, 5.0))[0] == "departure"
