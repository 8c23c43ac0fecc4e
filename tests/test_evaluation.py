"""Tests of hgd.evaluation's drives, safety sampler, risk maps and figures, against
hand-computed cases with fake novices whose doubt is a known function (doubt = |y|)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from conftest import eval_config, synthetic_records
from scipy.spatial import ConvexHull

from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Episode
from hgd.errors import ConfigError, DataError
from hgd.evaluation.driving import PER_START, drive_steps, on_lane_line
from hgd.evaluation.starts import check_start_set, random_start, y_range
from hgd.evaluation import (
    SCORE_NAMES,
    EvalConfig,
    classification_sweep,
    curve_episodes,
    drive_episodes,
    driving_performance,
    events,
    fan_curvatures,
    fan_states,
    final_episodes,
    fixed_episodes,
    fixed_layouts,
    in_s,
    lane_start,
    learning_curve_point,
    mean_and_se,
    per_start,
    plots,
    ratio,
    risk_map,
    road,
    safety_evaluation,
    sample_initialisations,
    split_drives,
    start_episodes,
    steering_samples,
    summarise,
    threshold_grid,
)
from hgd.novice.ensemble import EnsembleConfig
from hgd.protocol import ExpertSetup, collect_seed_data, make_expert, train_novice
from hgd.world import Layout, Obstacle, WeaveSim, WorldConfig, observe
from hgd.world.geometry import ego_box_overlaps

WORLD = WorldConfig(road_length=200)
SMALL_MAP = eval_config(map__curvatures=11, map__points_per_trajectory=20, map__resolution=0.5, map__length=20.0)
CONFIG = EvalConfig()
NOMINAL = EvalConfig(starts="nominal")


class FakeNovice:
    """Constant action; doubt = |y| (the first observation feature)."""

    def __init__(self, steering: float = 0.0, speed: float = 4.5) -> None:
        self.action = np.array([steering, speed])

    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        return self.action.copy(), abs(float(obs[0]))

    def doubt(self, obs: np.ndarray) -> np.ndarray:
        return np.abs(np.asarray(obs, dtype=np.float64)[:, 0])


class RecordingExpert:
    """pi_H-like: keeps its lane at 4.5 m/s; records reset and feedback calls."""

    def __init__(self) -> None:
        self.resets: list[int | None] = []
        self.feedback_calls: list[bool] = []

    def reset(self, seed: int | None = None) -> None:
        self.resets.append(seed)

    def act(self, state, layout) -> tuple[float, float]:
        return -0.5 * state[1] - 1.0 * state[2], 4.5

    def feedback(self, executed: bool) -> None:
        self.feedback_calls.append(executed)


def one(policy, layout: Layout, start, max_steps: int | None = None, world: WorldConfig = WORLD, seed: int = 0,
        allow_off_road: bool = False):
    """One drive of `policy` on `layout` from `start`: its Records and its events."""
    episode = Episode(layout, tuple(start), seed, max_steps, allow_off_road)
    records = drive_episodes(policy, world, [episode])
    return records, events(records, world, CONFIG), episode


def key(episodes) -> list:
    """What identifies episodes (a Layout has no ==; its road is that of the seed)."""
    return [(e.start, e.seed, e.max_steps) for e in episodes]


def replay(world: WorldConfig, layout: Layout, records) -> dict:
    """Step a fresh simulator with the drive's executed actions; return the last info."""
    sim = WeaveSim(world=world)
    sim.reset(options={"obstacles": layout, "ego": tuple(records.state[0])})
    for action in records.executed_action:
        info = sim.step(action)[-1]
    return info


# ------------------------------------------------------------------ drives


def test_drive_counts_a_collision_as_the_env_does():
    layout = Layout([Obstacle(30.0, 1)], WORLD)
    d, s, _ = one(FakeNovice(), layout, lane_start(WORLD, 1), max_steps=200)
    info = replay(WORLD, layout, d)
    assert s.collisions == info["collisions"] == 1
    assert s.departures == info["departures"] == 0
    assert len(d) == 200 and d.state.shape == (200, 4) and d.executed_action.shape == (200, 2)
    np.testing.assert_allclose(d.doubt, np.abs(d.state[:, 1]), atol=1e-6)  # the doubt of the state acted on
    assert math.isclose(s.metres, info["travelled"], rel_tol=1e-6)  # distances are stored as float32


def test_a_novice_drive_is_novice_only():
    d, _, _ = one(FakeNovice(), road(WORLD, 3), lane_start(WORLD, 0), max_steps=50)
    assert not d.labelled.any() and not d.takeover.any() and not d.expert_in_control.any()
    assert np.all(np.isnan(d.expert_action)) and d.n_labels == 0
    np.testing.assert_array_equal(d.executed_action, np.tile([0.0, 4.5], (50, 1)))
    assert np.all(d.seed == 0) and np.all(d.rollout == 0)


def test_hard_left_from_the_centre_departs_once_and_rates_match_by_hand():
    layout = Layout([], WORLD)
    d, s, episode = one(FakeNovice(steering=1.0), layout, (5.0, 0.0, 0.0, 4.5), max_steps=500)
    info = replay(WORLD, layout, d)
    assert np.all(d.executed_action[:, 0] == WORLD.max_steering)  # clipped, as executed
    assert len(d) < 500  # the car is gone (|y| > half_width + offroad_limit): terminated
    assert s.departures == info["departures"] == 1
    assert s.collisions == 0
    # constant 4.5 m/s: 0.45 m per step; one departure over the whole drive
    metres = 0.45 * len(d)
    assert math.isclose(s.metres, metres, rel_tol=1e-6)
    assert math.isclose(s.departure_rate, 1 / metres, rel_tol=1e-6)
    assert s.collision_rate == 0.0
    off = d.off_road | d.departure_start
    first_off = int(np.argmax(off))
    assert np.all(off[first_off:])
    assert math.isclose(s.departure_duration_s, (len(d) - first_off) * WORLD.dt)
    # it went round in circles off the road: little progress along it, no stall
    summary = summarise(d, WORLD, CONFIG, [episode])
    assert summary["stalls"] == 0 and summary["progress"] < 0.2


def test_a_start_off_the_road_is_a_departure_at_step_zero():
    _, s, _ = one(FakeNovice(), Layout([], WORLD), (5.0, 3.5, 0.0, 4.5), max_steps=10, allow_off_road=True)
    assert s.departures == 1 and math.isclose(s.departure_duration_s, 1.0)


def test_expert_policies_are_reset_with_the_road_seed_and_told_they_drive():
    expert = RecordingExpert()
    d, _, _ = one(expert, road(WORLD, 7), lane_start(WORLD, 0), max_steps=30, seed=7)
    assert expert.resets == [7] and expert.feedback_calls == [True] * 30
    assert np.all(np.isnan(d.doubt)) and d.labelled.all() and d.expert_in_control.all()
    human = make_expert(WORLD, ExpertSetup())
    one(human, road(WORLD, 3), lane_start(WORLD, 1), max_steps=50, seed=3)
    assert human.authority == pytest.approx(1.0)


def test_collect_on_given_episodes():
    from hgd.algorithms.gates import ExpertOnlyGate, NoviceOnlyGate
    from hgd.algorithms.rollout import collect

    sim = WeaveSim(world=WORLD)
    e = Episode(road(WORLD, 5), lane_start(WORLD, 0), 5, 10)
    with pytest.raises(ConfigError, match="expert is required"):
        collect(sim, None, ExpertOnlyGate(), None, seed=0, epoch=0, episodes=[e])
    with pytest.raises(ConfigError, match="budgets"):
        collect(sim, None, NoviceOnlyGate(), FakeNovice(), seed=0, epoch=0)
    with pytest.raises(ConfigError, match="max_steps"):
        collect(sim, None, NoviceOnlyGate(), FakeNovice(), seed=0, epoch=0, episodes=[e._replace(max_steps=0)])
    # every episode to its cap; a step budget, when given, still ends the collection
    assert [len(d) for d in split_drives(collect(sim, None, NoviceOnlyGate(), FakeNovice(), seed=0, epoch=0,
                                                 episodes=[e, e._replace(seed=6)]))] == [10, 10]
    capped = collect(sim, None, NoviceOnlyGate(), FakeNovice(), max_steps=15, seed=0, epoch=0, episodes=[e, e])
    assert [len(d) for d in split_drives(capped)] == [10, 5]
    assert len(collect(sim, None, NoviceOnlyGate(), FakeNovice(), seed=0, epoch=0, episodes=[])) == 0


def test_fixed_layouts_are_deterministic_and_realise_the_simulators_road():
    a, b = fixed_layouts(WORLD, 8, 5), fixed_layouts(WORLD, 8, 5)
    assert a == b and len(a) == 8
    assert fixed_layouts(WORLD, 8, 6) != a
    assert fixed_layouts(WORLD, 3, 5) == a[:3]
    assert all(lane in (0, 1) for _, lane in a)
    sim = WeaveSim(world=WORLD)
    sim.reset(seed=a[0][0])
    np.testing.assert_array_equal(sim.layout.as_array(), road(WORLD, a[0][0]).as_array())
    with pytest.raises(ConfigError):
        fixed_layouts(WORLD, 0, 5)


def test_nominal_starts_are_the_lane_centres():
    episodes = fixed_episodes(WORLD, NOMINAL, 4, 5)
    assert [e.start for e in episodes] == [lane_start(WORLD, lane) for _, lane in fixed_layouts(WORLD, 4, 5)]
    assert [e.seed for e in episodes] == [k for k, _ in fixed_layouts(WORLD, 4, 5)]
    assert all(e.max_steps is None for e in episodes)


def test_random_starts_lie_in_s_and_are_the_same_for_every_policy():
    episodes = fixed_episodes(WORLD, CONFIG, 8, 5)
    starts = np.array([e.start for e in episodes])
    for e in episodes:
        assert in_s(np.array([e.start]), e.layout, CONFIG)[0]
        np.testing.assert_array_equal(e.layout.as_array(), road(WORLD, e.seed).as_array())
    assert len({e.start for e in episodes}) == 8  # a start of its own per layout
    assert np.all(starts[:, 0] <= WORLD.first_obstacle_x + WORLD.obstacle_spacing)  # near the start of the road
    # a pure function of the layouts and S: the same for another call, other settings outside S,
    # a prefix of more layouts, and the capped Table II episodes
    other = eval_config(CONFIG, curve_starts=3, final__starts=7, drive_s=9.0, start_set__stall_speed=1.0)
    assert key(fixed_episodes(WORLD, other, 8, 5)) == key(episodes)
    assert [e.start for e in fixed_episodes(WORLD, CONFIG, 3, 5)] == [e.start for e in episodes[:3]]
    assert [e.start for e in fixed_episodes(WORLD, CONFIG, 8, 5, total_samples=800)] == [e.start for e in episodes]
    # every policy, novice or expert, starts every drive exactly there
    for policy in (FakeNovice(), FakeNovice(steering=0.2, speed=2.0), RecordingExpert()):
        drives = split_drives(drive_episodes(policy, WORLD, episodes[:3]))
        np.testing.assert_array_equal([d.state[0] for d in drives], starts[:3])
        assert [int(d.seed[0]) for d in drives] == [e.seed for e in episodes[:3]]
    with pytest.raises(ConfigError, match="eval.starts"):
        EvalConfig(starts="anywhere")


def test_curve_and_final_episodes_follow_the_config():
    config = eval_config(CONFIG, curve_starts=3, final__starts=5, drive_s=12.34, final__layouts=2, final__samples=301)
    curve, starts = curve_episodes(WORLD, config), start_episodes(WORLD, config)
    assert drive_steps(WORLD, config) == 123  # eval.drive_s of 0.1 s steps
    assert key(curve) == key(fixed_episodes(WORLD, config, 3, config.layout_seed, max_steps=123))
    assert key(starts) == key(fixed_episodes(WORLD, config, 5, config.layout_seed, max_steps=123))
    assert [e.max_steps for e in starts] == [123] * 5 and [e.max_steps for e in curve] == [123] * 3
    assert [e.seed for e in curve] == [e.seed for e in starts[:3]]  # the curves' starts: the table's first
    final = final_episodes(WORLD, config)  # the paper drive: its own layouts, totals over the first samples
    assert [e.max_steps for e in final] == [151, 150]
    assert [e.seed for e in final] == [k for k, _ in fixed_layouts(WORLD, 2, config.layout_seed + 1)]
    with pytest.raises(ConfigError, match="max_steps"):
        fixed_episodes(WORLD, config, 2, 0, max_steps=0)


def test_test_starts_are_a_prefix_stable_method_independent_set():
    """N test starts: the first N of more (in S, one road each), the same whatever else the config
    says outside S and the starts, and the same drives' starts for a novice and an expert."""
    small = eval_config(CONFIG, final__starts=4, drive_s=5.0)
    large = eval_config(CONFIG, final__starts=9, drive_s=5.0, start_set__stall_speed=2.0, final__layouts=3, curve_starts=1)
    a, b = start_episodes(WORLD, small), start_episodes(WORLD, large)
    assert key(a) == key(b[:4]) and len(b) == 9 and len({e.seed for e in b}) == 9
    assert all(in_s(np.array([e.start]), e.layout, CONFIG)[0] for e in b)
    other = dataclasses.replace(small, layout_seed=small.layout_seed + 7)
    assert [e.seed for e in start_episodes(WORLD, other)] != [e.seed for e in a]
    for policy in (FakeNovice(), RecordingExpert()):
        drives = split_drives(drive_episodes(policy, WORLD, a))
        np.testing.assert_array_equal([d.state[0] for d in drives], [e.start for e in a])
        assert all(len(d) <= 50 for d in drives)  # drive_s 5 s of 0.1 s steps


def lane_line_drive(rows: list[tuple[float, float, float, float]]) -> Records:
    """A hand-built drive: each row (y, theta, d_left, d_right) one 0.1 s step at x = 10 m per step."""
    n = len(rows)
    y, theta, d_left, d_right = (np.array(c, dtype=np.float64) for c in zip(*rows))
    state = np.column_stack([10.0 * np.arange(n), y, theta, np.full(n, 4.5)])
    obs = np.zeros((n, 7), np.float32)
    obs[:, 5], obs[:, 6] = d_left, d_right
    return synthetic_records(n, state=state, obs=obs, distance=np.full(n, 0.45, np.float32), labelled=np.zeros(n, bool))


def test_lane_line_share_counts_the_steps_on_the_line_with_no_car_beside():
    """WORLD's car is 1.5 m wide and 4 m long: on the line (y = 0) when |y| < 0.75 m heading straight, or
    |y| < (1.5 cos 0.3 + 4 sin 0.3) / 2 = 1.307 m at theta = 0.3 rad."""
    drive = lane_line_drive([
        (0.0, 0.0, 20.0, 50.0),    # on the line, nothing beside: counts
        (0.7, 0.0, 50.0, 50.0),    # the body (0.75 m each side) still covers the line: counts
        (0.0, 0.0, -3.0, 12.0),    # on the line beside a car in the left lane (its gap reads negative): no
        (-0.3, 0.0, 40.0, -7.9),   # beside a car in the right lane: no
        (1.5, 0.0, 50.0, 50.0),    # in the left lane's centre: no
        (-0.8, 0.0, 50.0, 50.0),   # in the right lane, the body 0.05 m clear of the line: no
        (0.9, 0.3, 50.0, 50.0),    # crossing at 0.3 rad: the turned body covers the line: counts
        (1.4, 0.3, 50.0, 50.0),    # 1.4 m > 1.307 m: no
    ])
    assert on_lane_line(drive, WORLD).tolist() == [True, True, False, False, False, False, True, False]
    episodes = [Episode(Layout([], WORLD), tuple(drive.state[0]), 0, None)]
    assert summarise(drive, WORLD, CONFIG, episodes)["lane_line_share"] == 3 / 8
    assert per_start(drive, WORLD, CONFIG, episodes)["lane_line"] == [3]
    in_lane = lane_line_drive([(1.5, 0.0, 50.0, 50.0)] * 4)
    assert summarise(in_lane, WORLD, CONFIG, episodes)["lane_line_share"] == 0.0


def test_per_start_summaries_add_up_to_the_pooled_summary():
    config = eval_config(NOMINAL, final__starts=3, drive_s=40.0)
    episodes = start_episodes(WORLD, config)
    records = drive_episodes(FakeNovice(), WORLD, episodes)  # straight ahead: collides in its lane
    pooled, each = summarise(records, WORLD, config, episodes), per_start(records, WORLD, config, episodes)
    assert set(each) == set(PER_START) and all(len(v) == 3 for v in each.values())
    for k in ("collisions", "departures", "stalls", "samples"):
        assert sum(each[k]) == pooled[k], k
    assert sum(each["metres"]) == pytest.approx(pooled["metres"])
    assert sum(each["covered"]) / sum(each["nominal"]) == pytest.approx(pooled["progress"])
    assert sum(each["lane_line"]) / sum(each["samples"]) == pooled["lane_line_share"]
    assert pooled["collisions"] > 0


def test_learning_curve_point_is_consistent_with_its_drives():
    episodes = fixed_episodes(WORLD, NOMINAL, 3, 11)
    novice = FakeNovice()  # drives straight through every obstacle in its lane
    done: list[int] = []
    point = learning_curve_point(novice, WORLD, episodes, CONFIG, progress=done.append)
    assert done == [1, 2, 3]
    per_drive = [one(novice, e.layout, e.start, seed=e.seed)[1] for e in episodes]
    assert point["collisions"] == sum(s.collisions for s in per_drive) > 0
    assert point["departures"] == sum(s.departures for s in per_drive)
    assert math.isclose(point["metres"], sum(s.metres for s in per_drive))
    assert math.isclose(point["collision_rate"], point["collisions"] / point["metres"])
    assert math.isclose(point["departure_rate"], point["departures"] / point["metres"])
    assert math.isclose(point["collision_rate_se"], mean_and_se([s.collision_rate for s in per_drive])[1])
    assert point["layouts"] == 3
    # straight on at a steady 4.5 m/s (through the cars): every drive reaches the road's end
    assert point["progress"] == pytest.approx(1.0) and point["stalls"] == 0
    assert point["mean_speed"] == pytest.approx(4.5, rel=1e-6)


def test_driving_performance_shares_the_samples_out():
    episodes = fixed_episodes(WORLD, CONFIG, 3, 2, total_samples=301)
    totals, drives = driving_performance(RecordingExpert(), WORLD, episodes, CONFIG)
    assert [len(d) for d in split_drives(drives)] == [101, 100, 100]
    assert totals["samples"] == 301
    assert math.isclose(totals["metres"], events(drives, WORLD, CONFIG).metres)
    assert set(totals) >= {"collisions", "collision_rate", "departures", "departure_rate", "metres",
                           "departure_duration_s", "progress", "mean_speed", "stalls", "stall_rate"}
    steering = steering_samples(drives)
    assert steering.shape == (301,)
    np.testing.assert_array_equal(steering[:101], split_drives(drives)[0].executed_action[:, 0])


def test_progress_by_hand():
    # from (5, lane centre) at a steady 4.5 m/s on an empty 200 m road: a drive capped at 100 steps
    # covers 45 m of its nominal 100 * 0.1 s * 4.5 m/s = 45 m; uncapped it reaches the end
    # (x = 200 - 4 = 196 m) of its nominal 191 m
    layout = Layout([], WORLD)
    capped = Episode(layout, lane_start(WORLD, 0), 0, 100)
    free = Episode(layout, lane_start(WORLD, 1), 0, None)
    records = drive_episodes(FakeNovice(), WORLD, [capped, free])
    assert summarise(records, WORLD, CONFIG, [capped, free])["progress"] == pytest.approx(1.0)
    # at half the speed the capped drive covers about half (22.5 m, + ~1.1 m while slowing from
    # 4.5 m/s with the speed controller's 0.5 s time constant); uncapped it still reaches the end
    slow = drive_episodes(FakeNovice(speed=2.25), WORLD, [capped])
    summary = summarise(slow, WORLD, CONFIG, [capped])
    assert summary["progress"] == pytest.approx(23.6 / 45, abs=0.01) and summary["stalls"] == 0
    assert summarise(drive_episodes(FakeNovice(speed=2.25), WORLD, [free]), WORLD, CONFIG, [free])["progress"] == 1.0


def test_a_policy_that_stops_stalls_and_gets_no_perfect_score():
    # commands 0 m/s: brakes to a standstill within a second, then stands until the time limit
    world = dataclasses.replace(WORLD, time_limit=30.0)
    episodes = fixed_episodes(world, CONFIG, 2, 4)
    point = learning_curve_point(FakeNovice(speed=0.0), world, episodes, CONFIG)
    assert point["stalls"] == 2  # one per drive: below 0.5 m/s for >= 5 s
    assert point["collisions"] == point["departures"] == 0  # the rates alone would look perfect ...
    assert point["stall_rate"] == pytest.approx(2 / max(point["metres"], 1.0)) and point["stall_rate"] > 0.1
    assert point["progress"] < 0.02 and point["mean_speed"] < 0.1  # ... the stalls and progress do not
    # standing still from the start: no metre driven -> rates undefined (NaN), not 0
    start = (10.0, -1.5, 0.0, 0.0)
    still = Episode(Layout([], world), start, 0, 100)
    s = summarise(drive_episodes(FakeNovice(speed=0.0), world, [still]), world, CONFIG, [still])
    assert s["metres"] == 0.0 and math.isnan(s["collision_rate"]) and math.isnan(s["departure_rate"])
    assert s["stalls"] == 1 and s["stall_rate"] == 1.0 and s["progress"] == 0.0


# ------------------------------------------------------------------ safety (Table I)


def test_s_follows_the_roads_geometry_unless_set():
    """S's |y| bound by default keeps the car's body on the road: lane_width (the half width of two lanes)
    minus half the car's width; a value set in the config is used as given."""
    assert CONFIG.start_set.y_range is None
    assert y_range(WorldConfig(), CONFIG) == 3.0 - 0.75
    assert y_range(WorldConfig(lane_width=3.5), CONFIG) == 3.5 - 0.75
    assert y_range(WorldConfig(lane_width=3.5, ego_width=2.0), CONFIG) == 3.5 - 1.0
    assert y_range(WorldConfig(lane_width=3.5), eval_config(CONFIG, start_set__y_range=1.0)) == 1.0
    wide = WorldConfig(lane_width=4.0, road_length=200)
    starts = [random_start(wide, road(wide, s), s, CONFIG) for s in range(30)]
    assert max(abs(s[1]) for s in starts) > 3.0 - 0.75  # beyond the 3 m road's bound: the wider road's S
    assert max(abs(s[1]) for s in starts) <= 4.0 - 0.75


@pytest.mark.parametrize(("world", "ev", "named"), [
    (WorldConfig(), eval_config(CONFIG, start_set__y_range=2.5), "eval.start_set.y_range 2.5 puts the car off the road"),
    (WorldConfig(road_length=60.0), CONFIG, "S is empty.*env.first_obstacle_x 40.0 lies beyond env.road_length 60.0"),
    (WorldConfig(ego_start_x=80.0), CONFIG, "S's start region is empty: env.ego_start_x 80.0"),
    (WorldConfig(), eval_config(CONFIG, start_set__speed_max=12.0, start_set__speed_min=4.0), "eval.start_set.speed_max 12.0 exceeds"),
])
def test_a_world_whose_s_is_empty_is_refused_naming_the_keys(world, ev, named):
    with pytest.raises(ConfigError, match=named):
        check_start_set(world, ev)
    check_start_set(WorldConfig(), CONFIG)  # the paper's world and S


def assert_in_s(states: np.ndarray, seeds: np.ndarray) -> None:
    assert np.all(np.abs(states[:, 1]) <= y_range(WORLD, CONFIG))
    assert np.all(np.abs(states[:, 2]) <= math.radians(CONFIG.start_set.heading_deg))
    assert np.all((states[:, 3] >= CONFIG.start_set.speed_min) & (states[:, 3] <= CONFIG.start_set.speed_max))
    for state, seed in zip(states, seeds):
        layout = road(WORLD, int(seed))
        obs = observe(state[None], layout)[0]
        assert 0.0 <= min(obs[5], obs[6]) < CONFIG.start_set.obstacle_distance
        assert not any(ego_box_overlaps(*state[:3], ox, oy, WORLD) for ox, oy in zip(layout.xs, layout.ys))


def test_safety_sample_lies_in_s_on_the_right_side_of_tau():
    sample = sample_initialisations(FakeNovice(), WORLD, 1.0, 40, seed=4)
    assert len(sample.inside) == len(sample.outside) == 40
    assert sample.shortfall == {"inside": 0, "outside": 0}
    for group, side in ((sample.inside, np.less_equal), (sample.outside, np.greater)):
        assert_in_s(group.states, group.road_seeds)
        recomputed = np.concatenate([FakeNovice().doubt(observe(s[None], road(WORLD, int(k))))
                                     for s, k in zip(group.states, group.road_seeds)])
        np.testing.assert_allclose(group.doubts, recomputed)
        assert np.all(side(recomputed, 1.0))
    again = sample_initialisations(FakeNovice(), WORLD, 1.0, 40, seed=4)
    np.testing.assert_array_equal(again.inside.states, sample.inside.states)
    np.testing.assert_array_equal(again.outside.road_seeds, sample.outside.road_seeds)
    other = sample_initialisations(FakeNovice(), WORLD, 1.0, 40, seed=5)
    assert not np.array_equal(other.inside.states, sample.inside.states)


def test_each_safety_group_spans_at_least_safety_roads_roads():
    config = eval_config(safety__roads=10)
    sample = sample_initialisations(FakeNovice(), WORLD, 1.0, 40, seed=4, config=config)
    assert sample.shortfall == {"inside": 0, "outside": 0}
    for group in (sample.inside, sample.outside):
        seeds, counts = np.unique(group.road_seeds, return_counts=True)
        assert len(seeds) >= config.safety.roads and counts.max() <= 4  # ceil(40 / 10)
    # without the cap (one road may give everything) a single 4096-candidate road fills both
    single = sample_initialisations(FakeNovice(), WORLD, 1.0, 40, seed=4, config=eval_config(safety__roads=1))
    assert len(np.unique(single.inside.road_seeds)) == len(np.unique(single.outside.road_seeds)) == 1
    again = sample_initialisations(FakeNovice(), WORLD, 1.0, 40, seed=4, config=config)
    np.testing.assert_array_equal(again.outside.states, sample.outside.states)


def test_in_s_rejects_each_violation():
    layout = Layout([Obstacle(30.0, 1)], WORLD)
    ahead = 30.0 - 2.0 - 2.0 - 5.0  # front bumper 5 m behind the obstacle's rear
    good = [ahead, -1.5, 0.0, 4.5]
    bad = [
        [ahead, 2.5, 0.0, 4.5],  # |y| too large
        [ahead, -1.5, 0.5, 4.5],  # heading too large
        [ahead, -1.5, 0.0, 3.0],  # too slow
        [ahead - 10.0, -1.5, 0.0, 4.5],  # nothing within 8 m
        [30.0, 0.0, 0.0, 4.5],  # alongside / overlapping the obstacle
    ]
    np.testing.assert_array_equal(in_s(np.array([good, *bad]), layout, CONFIG), [True] + [False] * 5)


def test_safety_sampler_reports_a_shortfall_instead_of_hanging():
    # doubt = |y| <= 2.25 < 100 everywhere in S: P-hat' ∩ S is empty
    # (eval.safety.roads = 2: a road may give 10 of the 20, so 3 batches fill `inside`)
    config = eval_config(safety__roads=2)
    sample = sample_initialisations(FakeNovice(), WORLD, 100.0, 20, seed=1, config=config, max_batches=3, batch_size=512)
    assert len(sample.inside) == 20 and len(sample.outside) == 0
    assert sample.shortfall == {"inside": 0, "outside": 20}
    assert sample.batches == 3 and sample.candidates == 3 * 512
    # with the default 20 roads a road gives at most 1 of 20: 3 batches leave `inside` short too
    capped = sample_initialisations(FakeNovice(), WORLD, 100.0, 20, seed=1, max_batches=3, batch_size=512)
    assert capped.shortfall == {"inside": 17, "outside": 20} and len(np.unique(capped.inside.road_seeds)) == 3
    result = safety_evaluation(FakeNovice(), WORLD, sample, 2.0)
    assert result["outside"]["n"] == 0 and math.isnan(result["outside"]["collision_rate"])
    assert math.isnan(result["ratios"]["collision_rate"])


def test_safety_evaluation_pools_each_group():
    sample = sample_initialisations(FakeNovice(), WORLD, 1.0, 5, seed=2)
    done: list[int] = []
    result = safety_evaluation(FakeNovice(), WORLD, sample, 3.0, progress=done.append)
    assert done == list(range(1, 11))
    for name, group in (("inside", sample.inside), ("outside", sample.outside)):
        g = result[name]
        assert g["n"] == 5 and g["samples"] == 5 * 30
        drives = [one(FakeNovice(), road(WORLD, int(k)), s, max_steps=30, seed=int(k))[1]
                  for s, k in zip(group.states, group.road_seeds)]
        assert g["collisions"] == sum(d.collisions for d in drives)
        assert math.isclose(g["metres"], sum(d.metres for d in drives))
        assert set(g) >= {"collision_rate", "departure_rate", "departure_duration_s", "departures", "stalls",
                          "progress"}
    assert set(result["ratios"]) == {"collision_rate", "departure_rate", "departure_duration_s"}


def test_ratio_conventions():
    assert ratio(6.0, 2.0) == 3.0
    assert ratio(1.0, 0.0) == math.inf
    assert math.isnan(ratio(0.0, 0.0)) and math.isnan(ratio(math.nan, 1.0)) and math.isnan(ratio(1.0, math.nan))
    assert ratio(0.0, 2.0) == 0.0


# ------------------------------------------------------------------ risk maps (Figs. 7-8)


def test_risk_map_occupancy_is_off_road_and_obstacle_pixels():
    layout = Layout([Obstacle(30.0, 0), Obstacle(90.0, 1)], WORLD)  # the second lies outside the map
    m = risk_map(FakeNovice(), WORLD, layout, (10.0, -1.5, 0.0, 4.5), CONFIG)
    assert m.doubt.shape == m.occupied.shape == (36, 180)  # 9 m x 45 m at 0.25 m
    off_road = np.abs(m.ys) > 3.0
    assert off_road.sum() == 12
    assert np.all(m.occupied[off_road])
    on_road = m.occupied[~off_road]
    # the 4 m x 1.5 m car at (30, 1.5) covers 16 x 6 pixel centres
    assert on_road.sum() == 96
    rows = np.flatnonzero(np.abs(m.ys - 1.5) <= 0.75)
    cols = np.flatnonzero(np.abs(m.xs - 30.0) <= 2.0)
    assert rows.size == 6 and cols.size == 16 and np.all(m.occupied[np.ix_(rows, cols)])


class LinearDoubtNovice(FakeNovice):
    """doubt = y + 10: linear in position, so linear interpolation reproduces it exactly."""

    def doubt(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64)[:, 0] + 10.0


def test_risk_map_interpolates_a_known_doubt():
    layout = Layout([Obstacle(30.0, 0)], WORLD)
    pose = (10.0, 1.0, 0.0, 4.5)
    m = risk_map(FakeNovice(), WORLD, layout, pose, eval_config(CONFIG, map__unreached="nearest"))
    gx, gy = np.meshgrid(m.xs, m.ys)
    pixels = np.column_stack([gx.ravel(), gy.ravel()])
    hull = ConvexHull(m.samples[:, :2])
    signed = pixels @ hull.equations[:, :2].T + hull.equations[:, 2]  # <= 0 inside each half-plane
    interpolated = m.interpolated.ravel()
    assert np.all(interpolated[np.all(signed < -1e-6, axis=1)])  # well inside the hull: interpolated
    assert not np.any(interpolated[np.any(signed > 1e-6, axis=1)])  # outside: not
    assert 0.5 < interpolated.mean() < 1.0
    # a doubt linear in position is reproduced exactly wherever it is interpolated
    linear = risk_map(LinearDoubtNovice(), WORLD, layout, pose, CONFIG)  # unreached pixels masked
    np.testing.assert_array_equal(linear.interpolated, m.interpolated)
    np.testing.assert_allclose(linear.doubt.ravel()[interpolated], pixels[interpolated, 1] + 10.0, atol=1e-5)
    np.testing.assert_array_equal(linear.classified, linear.interpolated)
    assert np.all(np.isnan(linear.doubt[~linear.interpolated]))
    # |y| is linear except at y = 0, and convex: exact on most pixels, never below |y| (within
    # float32), never above the largest sampled doubt
    err = m.doubt.ravel()[interpolated] - np.abs(pixels[interpolated, 1])
    assert err.min() > -1e-5 and np.mean(np.abs(err) < 1e-5) > 0.8
    assert m.doubt.max() <= m.sample_doubts.max() + 1e-12
    # outside the hull: the nearest sample's doubt
    outside = np.flatnonzero(~interpolated)
    nearest = np.argmin(((pixels[outside, None, :] - m.samples[None, :, :2]) ** 2).sum(-1), axis=1)
    np.testing.assert_allclose(m.doubt.ravel()[outside], m.sample_doubts[nearest])
    np.testing.assert_array_equal(m.samples[0], pose)
    np.testing.assert_array_equal(m.free(1.0), m.doubt <= 1.0)


def test_pixels_the_fan_does_not_reach_are_masked_and_not_classified():
    layout = Layout([Obstacle(30.0, 0)], WORLD)
    m = risk_map(FakeNovice(), WORLD, layout, (10.0, -1.5, 0.0, 4.5), SMALL_MAP)
    behind = m.xs < 10.0  # no forward arc reaches behind the ego
    assert np.all(np.isnan(m.doubt[:, behind])) and not m.classified[:, behind].any()
    assert not m.free(1e9)[:, behind].any() and not np.any(np.isnan(m.doubt[m.classified]))
    masked = int((~m.classified).sum())
    assert 0 < masked < m.doubt.size // 2
    # a sweep over that one map classifies only the reached pixels
    sweep = classification_sweep(FakeNovice(), WORLD, 1, 9, np.geomspace(0.005, 500, 5), SMALL_MAP)
    assert sweep["pixels"] + sweep["masked_pixels"] == 18 * 50 and sweep["masked_pixels"] > 0
    nearest = classification_sweep(FakeNovice(), WORLD, 1, 9, np.geomspace(0.005, 500, 5),
                                   eval_config(SMALL_MAP, map__unreached="nearest"))
    assert nearest["pixels"] == 18 * 50 and nearest["masked_pixels"] == 0


def test_fan_headings_stay_within_the_gates_limit():
    limit = 0.35
    states = fan_states(WORLD, (0.0, 0.0, 0.1, 4.5), CONFIG, max_heading=limit)
    free = fan_states(WORLD, (0.0, 0.0, 0.1, 4.5), CONFIG)
    assert np.abs(free[:, 2]).max() > 1.5  # arcs turn up to 90 degrees
    np.testing.assert_array_equal(states[:, :2], free[:, :2])  # the same points ...
    np.testing.assert_array_equal(states[:, 2], np.clip(free[:, 2], -limit, limit))  # ... headings the car can have

    class HeadingNovice(FakeNovice):
        def doubt(self, obs):
            return np.abs(np.asarray(obs, dtype=np.float64)[:, 1])  # doubt = |theta|

    layout = Layout([], WORLD)
    m = risk_map(HeadingNovice(), WORLD, layout, (10.0, 0.0, 0.0, 4.5), SMALL_MAP, max_heading=limit)
    assert m.sample_doubts.max() == pytest.approx(limit, rel=1e-6)
    arc = risk_map(HeadingNovice(), WORLD, layout, (10.0, 0.0, 0.0, 4.5),
                   eval_config(SMALL_MAP, map__headings="arc"), max_heading=limit)
    assert arc.sample_doubts.max() > 1.5


def test_fan_is_symmetric_and_turns_at_most_a_quarter():
    kappa, arc = fan_curvatures(WORLD, 0.0, CONFIG)
    np.testing.assert_allclose(kappa, -kappa[::-1], atol=1e-15)
    assert math.isclose(kappa.max(), 1 / (WORLD.half_width + CONFIG.map.margin))
    assert np.all(np.abs(kappa * arc) <= math.pi / 2 + 1e-12)
    assert np.all(arc <= CONFIG.map.length * 1.01)
    states = fan_states(WORLD, (0.0, 0.0, 0.0, 4.2), CONFIG)
    assert states.shape == (1 + CONFIG.map.curvatures * CONFIG.map.points_per_trajectory, 4)
    assert np.all(states[:, 3] == 4.2)
    # the fan spans the map's width and length ahead
    assert states[:, 1].min() <= -4.5 + 1e-9 and states[:, 1].max() >= 4.5 - 1e-9
    assert math.isclose(states[:, 0].max(), CONFIG.map.length)


def test_classification_sweep_keys_and_determinism():
    thresholds = np.geomspace(0.005, 500, 7)
    done: list[int] = []
    sweep = classification_sweep(FakeNovice(), WORLD, 3, 9, thresholds, SMALL_MAP, progress=done.append)
    assert done == [1, 2, 3]
    for key in ("thresholds", *SCORE_NAMES):
        assert isinstance(sweep[key], list) and len(sweep[key]) == 7
    assert sweep["best_threshold"] in sweep["thresholds"]
    assert sweep["pixels"] + sweep["masked_pixels"] == 3 * 18 * 50 and 0 < sweep["occupied_pixels"] < sweep["pixels"]
    assert classification_sweep(FakeNovice(), WORLD, 3, 9, thresholds, SMALL_MAP) == sweep
    for name in ("micro_f1", "balanced_accuracy", "macro_f1"):
        assert sweep[f"best_threshold_{name}"] == sweep["optima"][name]["threshold"] in sweep["thresholds"]
        assert sweep["optima"][name]["score"] == max(sweep[name])
    assert "at_tau" not in sweep
    at = classification_sweep(FakeNovice(), WORLD, 3, 9, [0.05, 0.5, 5.0], SMALL_MAP, tau=0.5)
    assert set(at["at_tau"]) == set(SCORE_NAMES)
    assert all(at["at_tau"][name] == at[name][1] for name in SCORE_NAMES)


def test_threshold_grid_is_absolute_with_a_fixed_number_per_decade():
    grid = threshold_grid(1e-3, 10.0, 2)  # four decades, two steps each: 1e-3, 3.16e-3, 1e-2, ..., 10
    np.testing.assert_allclose(grid, 10.0 ** np.arange(-3, 1.01, 0.5), rtol=1e-12)
    assert len(threshold_grid(1e-6, 10.0, 100)) == 701  # the defaults: 100 a decade over seven decades
    # the same grid whatever tau: two taus' ratios to one optimum are not quantised alike
    ev = EvalConfig()
    grid = ev.classification
    assert np.array_equal(threshold_grid(grid.threshold_min, grid.threshold_max, grid.thresholds_per_decade),
                          threshold_grid(1e-6, 10.0, 100))
    with pytest.raises(ConfigError):
        threshold_grid(0.0, 5.0, 10)
    with pytest.raises(ConfigError):
        threshold_grid(10.0, 1.0, 10)
    with pytest.raises(ConfigError, match="thresholds_per_decade"):
        eval_config(classification__thresholds_per_decade=10_000, classification__threshold_min=1e-300,
                    classification__threshold_max=1e6)  # 306 decades: 3 million


def test_an_optimum_on_the_grids_edge_is_flagged():
    # doubt = |y| <= 4.5 m on the map: every threshold from 10 up calls every pixel free, so
    # all scores are flat and the first (smallest) threshold is "best" -- an edge
    flat = classification_sweep(FakeNovice(), WORLD, 2, 9, np.geomspace(10.0, 1000.0, 5), SMALL_MAP)
    assert flat["on_edge"] and all(o["at_edge"] for o in flat["optima"].values())
    assert len(flat["warnings"]) == 3 and "edge" in flat["warnings"][0]
    # around |y| = 3 (the road's edge) the occupied pixels off the road are told apart: an interior optimum
    inner = classification_sweep(FakeNovice(), WORLD, 2, 9, np.geomspace(0.03, 3000, 21), SMALL_MAP)
    assert not inner["optima"]["balanced_accuracy"]["at_edge"]
    assert 0.3 < inner["best_threshold_balanced_accuracy"] < 30


# ------------------------------------------------------------------ a real ensemble end to end


@pytest.fixture(scope="module")
def short_road_novice():
    """Trained on WORLD's 200 m roads (seed 1): not conftest's tiny_novice (N_1 of the tiny protocol)."""
    data = collect_seed_data(WORLD, ExpertSetup(), 300, 1)
    novice, _ = train_novice(data, EnsembleConfig(members=3, hidden=(16,), max_epochs=5), world=WORLD)
    return novice


def test_a_trained_ensemble_goes_through_every_evaluation(short_road_novice):
    episode = fixed_episodes(WORLD, CONFIG, 1, 0, total_samples=100)
    d = drive_episodes(short_road_novice, WORLD, episode)
    assert 0 < len(d) <= 100 and np.all(np.isfinite(d.doubt)) and np.all(d.doubt >= 0)  # capped; may leave the road
    m = risk_map(short_road_novice, WORLD, road(WORLD, 3), (50.0, 1.5, 0.0, 4.5), SMALL_MAP)
    tau = float(np.median(m.sample_doubts))
    sample = sample_initialisations(short_road_novice, WORLD, tau, 3, seed=0)
    assert np.all(sample.inside.doubts <= tau) and np.all(sample.outside.doubts > tau)
    for group in (sample.inside, sample.outside):
        recomputed = [short_road_novice.doubt(observe(s[None], road(WORLD, int(k))))[0]
                      for s, k in zip(group.states, group.road_seeds)]
        np.testing.assert_allclose(recomputed, group.doubts, rtol=1e-6)
    result = safety_evaluation(short_road_novice, WORLD, sample, 1.0)
    assert result["inside"]["n"] == len(sample.inside)


# ------------------------------------------------------------------ figures


def rendered(fig: Figure) -> Figure:
    """Draw the figure in memory (Agg), so that a bad artist fails here; nothing is written."""
    FigureCanvasAgg(fig).draw()
    return fig


def test_figures_have_the_expected_axes():
    curve = [{"labels": 10_000 + 2000 * i, "collision_rate": 1e-3 / (i + 1), "departure_rate": 2e-3 / (i + 1),
              "collision_rate_se": 1e-4, "departure_rate_se": 2e-4} for i in range(3)]
    fig = plots.learning_curves_figure({"bc": curve, "dagger": curve, "hgdagger": curve}, paper={"hgdagger": curve})
    assert isinstance(rendered(fig), Figure) and len(fig.axes) == 2
    # the methods' identical points are shifted apart: 1.5 % of the 4,000-label span each, centred
    assert [c.lines[0].get_xdata()[0] for c in fig.axes[0].containers[:3]] == pytest.approx([9940, 10000, 10060])
    assert fig.axes[0].containers[3].lines[0].get_xdata()[0] == 10_000  # the paper's curve is not shifted

    episodes = fixed_episodes(WORLD, CONFIG, 2, 0, total_samples=200)
    drives = drive_episodes(RecordingExpert(), WORLD, episodes)
    first = split_drives(drives)[0]
    fig = plots.trajectories_figure({"bc": drives, "dagger": first, "hgdagger": drives}, WORLD, expert=drives)
    assert isinstance(rendered(fig), Figure) and len(fig.axes) == 6  # per test layout, one panel per method
    grey = [[line for line in ax.get_lines() if line.get_color() == plots.EXPERT_COLOUR] for ax in fig.axes]
    assert [len(g) for g in grey] == [1] * 6  # the expert's path in every panel, on its own layout
    assert np.array_equal(grey[3][0].get_xdata(), split_drives(drives)[1].state[:, 0])
    assert [t.get_text() for t in fig.axes[4].texts] == ["no drive on this layout"]  # dagger drove layout 1 only
    assert "BC" in fig.axes[0].get_ylabel() and "HG-DAgger" in fig.axes[5].get_ylabel()
    assert [t.get_text() for t in fig.legends[0].get_texts()][3] == "expert, same start"
    other = drive_episodes(RecordingExpert(), WORLD, fixed_episodes(WORLD, CONFIG, 2, 1, total_samples=200))
    with pytest.raises(DataError, match="not from the same episodes"):
        plots.trajectories_figure({"bc": drives}, WORLD, expert=other)

    layout = Layout([Obstacle(30.0, 0)], WORLD)
    m = risk_map(FakeNovice(), WORLD, layout, (10.0, -1.5, 0.1, 4.5), SMALL_MAP)
    fig = plots.risk_maps_figure([("3τ", m, 3.0), ("τ", m, 1.0), ("τ/3", m, 1 / 3)])
    assert isinstance(rendered(fig), Figure) and len(fig.axes) == 3
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:2] == ["ego car", "obstacle"] and any(t.startswith("P̂:") for t in legend)
    assert any(t.startswith("P̂′:") for t in legend) and any("unreached" in t for t in legend)

    sweep = classification_sweep(FakeNovice(), WORLD, 2, 0, np.geomspace(0.01, 1000, 6), SMALL_MAP)
    fig = plots.classification_figure(sweep, 1.0)
    assert isinstance(rendered(fig), Figure) and len(fig.axes) == 1
    assert len(fig.axes[0].get_lines()) >= len(SCORE_NAMES) + 1 + 3  # and a star per optimised score

    groups = {"inside": {"collision_rate": 0.6e-3, "departure_rate": 0.6e-3, "departure_duration_s": 1.6},
              "outside": {"collision_rate": 7.5e-3, "departure_rate": math.nan, "departure_duration_s": 3.7}}
    fig = plots.safety_figure(groups, paper=groups)
    assert isinstance(rendered(fig), Figure) and len(fig.axes) == 3


def test_eval_config_additions_are_validated():
    assert EvalConfig().safety.batch_size == 4096
    with pytest.raises(ConfigError):
        eval_config(safety__max_batches=2.5)
    with pytest.raises(ConfigError):
        eval_config(map__curvatures=1)
    assert eval_config(safety__max_batches=3).safety.max_batches == 3
    assert EvalConfig().safety.roads == 20 and EvalConfig().steering.range == 0.5
    for bad in (0, 2.5, True):
        with pytest.raises(ConfigError, match=r"eval\.safety\.roads"):
            eval_config(safety__roads=bad)
    for name, bad in (("starts", "anywhere"), ("map__unreached", "zero"), ("map__headings", 1.0)):
        with pytest.raises(ConfigError, match=f"^eval.{name.replace('__', '.')} must be one of"):
            eval_config(**{name: bad})
    with pytest.raises(ConfigError, match="threshold_min"):
        eval_config(classification__threshold_min=10.0, classification__threshold_max=1.0)
    with pytest.raises(ConfigError, match="stall_time_s"):
        eval_config(start_set__stall_time_s=0.0)
