"""Tests of the expert side: pi_H (ScriptedExpert), the simulated human and the human gate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hgd.errors import ConfigError
from hgd.experts import (
    ExpertConfig,
    GateConfig,
    HumanConfig,
    HumanGate,
    PermittedSet,
    ScriptedExpert,
    SimulatedHuman,
)
from hgd.experts.permitted import check_outside, envelope_heading, fit_permitted
from hgd.world import Layout, Obstacle, WorldConfig
from hgd.world.sim import WeaveSim

W = WorldConfig()  # the paper's 1 km road; drives use make_sim(state_only=True): pi_H reads states, not observations


def layout(*obstacles: tuple[float, int]) -> Layout:
    return Layout([Obstacle(x, lane) for x, lane in obstacles], W)


# --------------------------------------------------------------------------
# pi_H and the simulated human on random roads
# --------------------------------------------------------------------------


@pytest.mark.slow
def test_scripted_expert_is_safe_on_100_roads(make_sim):
    env = make_sim(state_only=True)
    expert = ScriptedExpert(env.world)
    collisions = departures = finished = 0
    for seed in range(100):
        env.reset(seed=seed)
        while True:
            _, _, term, trunc, info = env.step(expert.act(env.state, env.layout))
            if term or trunc:
                break
        collisions += info["collisions"]
        departures += info["departures"]
        finished += term and not trunc  # reached the road end within the time limit
    assert (collisions, departures) == (0, 0)
    assert finished == 100


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["human", "ideal"])
def test_simulated_human_is_safe_on_100_roads_and_stays_inside_its_permitted_set(make_sim, ideal_human, preset):
    """The permitted set P contains the expert's own envelope: driving alone, the expert spends
    < 0.1 % of its steps outside P (with the gate's default settings, which conf/ uses)."""
    from hgd.experts.gate import GateConfig, PermittedSet

    env = make_sim(state_only=True)
    person = {"human": HumanConfig(), "ideal": ideal_human}[preset]
    human = SimulatedHuman(ScriptedExpert(env.world), person, env.world.dt)
    permitted = PermittedSet(env.world, GateConfig())
    collisions = departures = finished = steps = outside = 0
    for seed in range(100):
        env.reset(seed=seed)
        human.reset(seed)
        while True:
            outside += not permitted.is_safe(env.state, env.layout)
            steps += 1
            action = human.act(env.state, env.layout)
            human.feedback(True)
            _, _, term, trunc, info = env.step(action)
            if term or trunc:
                break
        collisions += info["collisions"]
        departures += info["departures"]
        finished += term and not trunc
    assert (collisions, departures) == (0, 0)
    assert finished == 100
    assert outside / steps < 1e-3, f"{outside} of {steps} expert steps outside P"


def test_scripted_expert_hand_placed_decisions():
    expert = ScriptedExpert(W)
    # obstacle ahead in our (right) lane within plan_distance: go left, steer left (+)
    lay = layout((30.0, 1))
    assert expert.target_lane(10.0, -1.5, lay) == (0, 0)
    steering, speed = expert.act((10.0, -1.5, 0.0, 4.5), lay)
    assert 0 < steering <= 0.4 and speed == 4.5
    # pure pursuit by hand: lookahead max(6, 1.5 * 4.5) = 6.75, alpha = atan2(3, 6.75)
    alpha = math.atan2(3.0, 6.75)
    assert steering == pytest.approx(min(math.atan(2 * 2.65 * math.sin(alpha) / 6.75), 0.4))
    # obstacle farther than plan_distance (45 m): keep our lane, no steering on the centre line
    lay = layout((60.0, 1))
    assert expert.target_lane(10.0, -1.5, lay)[0] == 1
    assert expert.act((10.0, -1.5, 0.0, 4.5), lay) == (0.0, 4.5)
    # nothing ahead: keep the lane we are in
    assert expert.target_lane(10.0, 0.2, layout())[0] == 0
    assert expert.target_lane(10.0, -0.2, layout())[0] == 1
    # stuck right behind it in its lane: brake in proportion to the gap (gap 3 -> 0.8 * (3 - 1.5))
    lay = layout((17.0, 1))
    assert expert.act((10.0, -1.5, 0.0, 4.5), lay)[1] == pytest.approx(0.8 * (3.0 - 1.5))
    lay = layout((15.0, 1))  # gap 1 < standoff: stop
    assert expert.act((10.0, -1.5, 0.0, 4.5), lay)[1] == 0.0
    # steering saturates at the expert's max_steering
    assert expert.act((10.0, -1.5, -0.5, 4.5), layout((30.0, 1)))[0] == 0.4


# --------------------------------------------------------------------------
# presets and the human model
# --------------------------------------------------------------------------


def test_ideal_preset_labels_equal_scripted_expert_exactly(make_sim, ideal_human):
    env = make_sim(state_only=True)
    expert = ScriptedExpert(env.world)
    human = SimulatedHuman(expert, ideal_human, env.world.dt)  # conf/expert/ideal.yaml's person
    rng = np.random.default_rng(0)
    steps = 0
    for seed in range(2):
        env.reset(seed=seed)
        human.reset(seed)
        while True:
            s = env.state
            label = human.act(s, env.layout)
            assert label == expert.act(s, env.layout)
            executed = bool(rng.random() < 0.5)  # authority must not matter for the ideal human
            human.feedback(executed)
            a = label if executed else (label[0] + 0.05 * rng.standard_normal(), label[1])
            _, _, term, trunc, _ = env.step(a)
            steps += 1
            if term or trunc:
                break
    assert steps > 1000


def test_reaction_delay_and_overcorrection_by_hand():
    expert = ScriptedExpert(W)
    cfg = HumanConfig(reaction_delay=0.2, steering_noise=0.0, wheel_time_constant=0.0, overcorrection=0.0)
    human = SimulatedHuman(expert, cfg, W.dt)
    assert human.delay_steps == 2
    states = [(10.0 + i, -1.5 + 0.2 * i, 0.0, 4.5) for i in range(6)]
    lay = layout((30.0, 1))
    expected = [expert.act(s, lay) for s in states]
    got = [human.act(s, lay) for s in states]
    assert got[0] == expected[0] and got[1] == expected[0]  # nothing older yet: the first intent
    assert got[2:] == expected[:-2]  # two steps (0.2 s) late
    # overcorrection: authority 0.5 scales the intended steering by 1 + 1.0 * 0.5
    cfg = HumanConfig(reaction_delay=0.0, steering_noise=0.0, wheel_time_constant=0.0, overcorrection=1.0)
    human = SimulatedHuman(expert, cfg, W.dt)
    human.authority = 0.5
    s = (10.0, -1.5, 0.0, 4.5)
    assert human.act(s, layout((60.0, 1), (30.0, 0))) == (0.0, 4.5)
    s = (10.0, -1.2, 0.0, 4.5)
    intent = expert.act(s, layout())[0]
    assert human.act(s, layout())[0] == pytest.approx(1.5 * intent)


def test_authority_is_an_average_of_executed_commands():
    human = SimulatedHuman(ScriptedExpert(W), HumanConfig(), W.dt)
    assert human.authority == 1.0
    human.feedback(False)
    gain = 1 - math.exp(-0.1 / 1.0)
    assert human.authority == pytest.approx(1 - gain)
    for _ in range(200):
        human.feedback(False)
    assert human.authority < 1e-6
    human.reset(0)
    assert human.authority == 1.0


def test_same_seed_same_human(make_sim):
    env = make_sim(state_only=True)
    env.reset(seed=5)
    expert = ScriptedExpert(W)
    a, b = (SimulatedHuman(expert, HumanConfig(), W.dt) for _ in range(2))
    a.reset(11)
    b.reset(11)
    for _ in range(50):
        assert a.act(env.state, env.layout) == b.act(env.state, env.layout)
        env.step((0.05, 4.5))


def test_unseeded_human_is_reproducible(make_sim):
    # reset() / reset(None) is seed 0: a drive without a seed gives the same steering every time
    road = layout((40.0, 1), (75.0, 0), (110.0, 1))
    env = make_sim(road_length=150.0, state_only=True)
    start = (10.0, -1.5, 0.0, 4.5)
    expert = ScriptedExpert(env.world)

    def drive(human: SimulatedHuman, **seed) -> np.ndarray:
        """The human drives the road alone for at most 200 steps; their commands, in order."""
        human.reset(**seed)
        env.reset(options={"ego": start, "obstacles": road})
        actions = []
        for _ in range(200):
            action = human.act(env.state, env.layout)
            human.feedback(True)
            actions.append(action)
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        return np.array(actions)

    runs = [drive(SimulatedHuman(expert, HumanConfig(), env.world.dt)) for _ in range(2)]
    assert len(runs[0]) > 100
    np.testing.assert_array_equal(runs[0], runs[1])
    human = SimulatedHuman(expert, HumanConfig(), env.world.dt)
    np.testing.assert_array_equal(drive(human, seed=None), runs[0])
    np.testing.assert_array_equal(drive(human, seed=0), runs[0])
    assert not np.array_equal(drive(human, seed=1), runs[0])


def _shared_control(env: WeaveSim, human: SimulatedHuman, expert: ScriptedExpert, p_human: float, seeds
                    ) -> tuple[float, float]:
    """Mean |human steering - pi_H steering| on the visited states, and mean authority.

    Each step a seeded coin executes the human's action with probability p_human, else pi_H's
    action with steering noise (std 0.05 rad); the human is told whether it was executed.
    """
    rng = np.random.default_rng(123)
    deviations, authority = [], []
    for seed in seeds:
        env.reset(seed=seed)
        human.reset(seed)
        k = 0
        while True:
            s = env.state
            label, ideal = human.act(s, env.layout), expert.act(s, env.layout)
            deviations.append(abs(label[0] - ideal[0]))
            executed = bool(rng.random() < p_human)
            human.feedback(executed)
            if k >= 20:  # authority has settled after a couple of its 1 s time constants
                authority.append(human.authority)
            k += 1
            action = label if executed else (ideal[0] + 0.05 * rng.standard_normal(), ideal[1])
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
    return float(np.mean(deviations)), float(np.mean(authority))


def test_authority_effect_under_random_switching(make_sim):
    env = make_sim(state_only=True)
    expert = ScriptedExpert(W)
    human = SimulatedHuman(expert, HumanConfig(), W.dt)
    dev_continuous, auth_continuous = _shared_control(env, human, expert, 1.0, range(3))
    dev_switching, auth_switching = _shared_control(env, human, expert, 0.5, range(3))
    assert auth_continuous == 1.0
    assert 0.4 < auth_switching < 0.6
    assert dev_switching > 1.3 * dev_continuous
    # the effect is the over-correction: without it, the same switching barely changes the labels
    calm = SimulatedHuman(expert, dataclasses.replace(HumanConfig(), overcorrection=0.0), W.dt)
    calm_continuous, _ = _shared_control(env, calm, expert, 1.0, range(3))
    calm_switching, _ = _shared_control(env, calm, expert, 0.5, range(3))
    assert calm_continuous == dev_continuous  # a = 1: overcorrection plays no part
    assert calm_switching < 1.15 * calm_continuous
    assert dev_switching > 1.25 * calm_switching


# --------------------------------------------------------------------------
# the permitted set and the gate
# --------------------------------------------------------------------------


def test_permitted_set_hand_placed():
    p = PermittedSet(W, GateConfig())
    empty = layout()
    assert p.is_safe((10.0, -1.5, 0.0, 4.5), empty)
    assert p.is_safe((10.0, -1.5, 0.0, 4.5), empty, strict=True)
    # heading beyond 0.35 rad
    assert not p.is_safe((10.0, -1.5, 0.5, 4.5), empty)
    assert p.is_safe((10.0, 1.5, -0.3, 4.5), empty)  # drifts 1.33 m toward the median: fine
    assert not p.is_safe((10.0, -1.5, -0.3, 4.5), empty)  # ... toward the right edge: 2.83 > 2.05
    # the body 0.2 m clear of the edge: |y| <= 3 - 0.75 - 0.2 = 2.05
    assert p.is_safe((10.0, 2.0, 0.0, 4.5), empty)
    assert not p.is_safe((10.0, 2.1, 0.0, 4.5), empty)
    assert not p.is_safe((10.0, -2.1, 0.0, 4.5), empty)
    # drifting: from y = 1.5 at 0.2 rad, 4.5 sin(0.2) = 0.894 m in 1 s -> 2.39 > 2.05
    assert not p.is_safe((10.0, 1.5, 0.2, 4.5), empty)
    assert p.is_safe((10.0, -1.5, 0.2, 4.5), empty)
    # obstacle 3 m ahead in our lane (rear bumper at 15, our front at 12)
    assert not p.is_safe((10.0, -1.5, 0.0, 4.5), layout((17.0, 1)))
    # the same obstacle in the other lane
    assert p.is_safe((10.0, -1.5, 0.0, 4.5), layout((17.0, 0)))
    # a gap of 15 m: beyond ttc 2.5 s * 4.5 = 11.25 m but within return_ttc 4 s * 4.5 = 18 m
    lay = layout((29.0, 1))
    assert p.is_safe((10.0, -1.5, 0.0, 4.5), lay)
    assert not p.is_safe((10.0, -1.5, 0.0, 4.5), lay, strict=True)
    # heading at 0.3 rad for an obstacle in the other lane 6 m ahead: the swept path side-swipes it
    assert not p.is_safe((10.0, -1.5, 0.3, 4.5), layout((20.0, 0)))
    assert p.is_safe((10.0, -1.5, 0.3, 4.5), empty)
    # strict: off a lane centre by more than 0.4 m, or heading beyond 0.1 rad
    assert p.is_safe((10.0, -0.9, 0.0, 4.5), empty)
    assert not p.is_safe((10.0, -0.9, 0.0, 4.5), empty, strict=True)
    assert not p.is_safe((10.0, -1.5, 0.2, 4.5), empty, strict=True)


def test_gate_hysteresis():
    gate = HumanGate(W)
    empty = layout()
    safe = (10.0, -1.5, 0.0, 4.5)  # lane centre, aligned, nothing ahead: strictly safe
    assert gate.update(safe, empty) == (False, False)
    # unsafe heading: take control
    assert gate.update((10.0, -1.5, 0.5, 4.5), empty) == (True, True)
    # safe by the entry test, not by the return test (theta 0.2 > 0.1): keep control
    assert gate.update((10.0, -1.5, 0.2, 4.5), empty) == (True, False)
    # strictly safe, but min_hold (1 s = 10 steps of control) has not passed
    for _ in range(8):
        assert gate.update(safe, empty) == (True, False)
    assert gate.update(safe, empty) == (False, False)  # 10th step after the takeover: hand back
    assert gate.update(safe, empty) == (False, False)
    # an obstacle 3 m ahead in our lane at 4.5 m/s: take control again, the flag fires once
    ahead = layout((17.0, 1))
    flags = [gate.update(safe, ahead) for _ in range(5)]
    assert flags == [(True, True)] + [(True, False)] * 4


def test_gate_holds_until_strict_return():
    gate = HumanGate(W)
    empty = layout()
    assert gate.update((10.0, -1.5, 0.5, 4.5), empty) == (True, True)
    # 3 s in states that pass the entry test but not the return test: control is kept
    for state in [(10.0, -0.9, 0.0, 4.5), (10.0, -1.5, 0.2, 4.5), (10.0, -1.5, 0.0, 4.5)] * 10:
        lay = layout((29.0, 1)) if state == (10.0, -1.5, 0.0, 4.5) else empty  # 15 m gap: not 4 s clear
        assert gate.update(state, lay) == (True, False)
    # the first strictly safe state after min_hold hands back at once
    assert gate.update((10.0, -1.5, 0.0, 4.5), empty) == (False, False)
    gate.reset()
    assert not gate.in_control


def test_gate_takeover_counts():
    gate = HumanGate(W)
    empty = layout()
    unsafe, safe = (10.0, -1.5, 0.5, 4.5), (10.0, -1.5, 0.0, 4.5)
    sequence = [unsafe] * 3 + [safe] * 12 + [unsafe] + [safe] * 12
    results = [gate.update(s, empty) for s in sequence]
    assert sum(take for _, take in results) == 2
    assert [take for _, take in results].index(True) == 0
    assert results[15] == (True, True)
    # min_hold counts from the takeover (step 0), not from the last unsafe state (step 2): back at step 10
    assert [ctrl for ctrl, _ in results[:15]] == [True] * 10 + [False] * 5


def test_gate_keeps_a_wandering_novice_safe(make_sim):
    env = make_sim(state_only=True)
    w = env.world
    expert = ScriptedExpert(w)
    human = SimulatedHuman(expert, HumanConfig(), w.dt)
    gate = HumanGate(w)
    rng = np.random.default_rng(0)
    collisions = departures = takeovers = novice_steps = 0
    for seed in range(10):
        env.reset(seed=seed)
        human.reset(seed)
        gate.reset()
        bias = 0.0
        while True:
            s = env.state
            a_h = human.act(s, env.layout)
            bias = 0.95 * bias + 0.05 * rng.normal(0, 0.3)
            ctrl, take = gate.update(s, env.layout)
            takeovers += take
            novice_steps += not ctrl
            if ctrl:
                human.feedback(True)
            _, _, term, trunc, info = env.step(a_h if ctrl else (bias, 4.5))
            if term or trunc:
                break
        collisions += info["collisions"]
        departures += info["departures"]
    assert (collisions, departures) == (0, 0)
    assert takeovers >= 10
    assert novice_steps > 1000  # the novice does drive: the gate hands back


def test_novice_alone_is_unsafe(make_sim):
    """The counterfactual of the test above: without the gate the same novice crashes or leaves the road."""
    env = make_sim(state_only=True)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    bias = 0.0
    while True:
        bias = 0.95 * bias + 0.05 * rng.normal(0, 0.3)
        _, _, term, trunc, info = env.step((bias, 4.5))
        if term or trunc:
            break
    assert info["collisions"] + info["departures"] > 0


# --------------------------------------------------------------------------
# P fitted to the expert (hgd.experts.permitted)
# --------------------------------------------------------------------------


def test_the_heading_rule_by_hand():
    """max_heading = the expert's largest |theta| + 0.02 rad, up to a multiple of 0.05 rad, >= return_heading."""
    assert envelope_heading(0.358, 0.1) == 0.40  # the paper's world, the human preset
    assert envelope_heading(0.38, 0.1) == 0.40  # 0.40 exactly: no step more
    assert envelope_heading(0.408, 0.1) == 0.45  # 3.5 m lanes
    assert envelope_heading(0.457, 0.1) == 0.50  # 4 m lanes
    assert envelope_heading(0.02, 0.1) == 0.1  # never below the hand-back's heading


def fit(states, layouts, config=GateConfig()):
    return fit_permitted(W, config, np.array(states, dtype=np.float64), layouts)


def test_a_fit_where_the_expert_stays_inside_keeps_the_paper_worlds_limits():
    # each heading toward the median (a negative one from the left lane): the edge test holds
    states = [(10.0, -1.5, 0.0, 4.5), (10.0, -1.5, 0.2, 4.5), (10.0, 1.5, -0.358, 4.5), (10.0, -1.5, 0.1, 4.5)]
    result = fit(states, [layout()] * 4)
    assert result.gate == GateConfig(max_heading=0.40, edge_margin=0.2, lateral_margin=0.2, ttc=2.5)
    assert result.fitted == ("max_heading", "edge_margin", "lateral_margin", "ttc")
    assert (result.outside, result.steps, result.max_abs_heading) == (0, 4, 0.358)


def test_the_obstacle_test_is_loosened_by_the_fewest_steps_that_bring_the_expert_back():
    safe = [(10.0, -1.5, 0.0, 4.5)] * 99
    # 8 m behind a car in its own lane at 4.5 m/s: ttc 2.5 s looks 11.25 m ahead; 1.75 s (7.875 m) is the
    # largest step below that misses it; the lateral margin does not help
    ahead = fit([*safe, (10.0, -1.5, 0.0, 4.5)], [layout()] * 99 + [layout((22.0, 1))])
    assert (ahead.gate.ttc, ahead.gate.lateral_margin, ahead.outside) == (1.75, 0.2, 0)
    # beside a car in the other lane (its centre at y = 1.5) 1.63 m away: the body's 0.75 m plus the car's
    # 0.75 m leave 0.13 m, under the 0.2 m margin; 0.1 m (two steps) lets it pass; ttc does not help
    beside = fit([*safe, (10.0, -0.13, 0.0, 4.5)], [layout()] * 99 + [layout((10.0, 0))])
    assert (beside.gate.lateral_margin, beside.gate.ttc, beside.outside) == (0.1, 2.5, 0)
    # a limit set in the config is neither fitted nor loosened, and too many steps outside are refused by name
    fixed = fit([*safe, (10.0, -1.5, 0.0, 4.5)], [layout()] * 99 + [layout((22.0, 1))], GateConfig(ttc=2.5))
    assert (fixed.gate.ttc, fixed.outside, "ttc" in fixed.fitted) == (2.5, 1, False)
    with pytest.raises(ConfigError, match=r"1 of the expert's 100 D_BC steps \(1.00%\).*expert\.gate\.ttc=2\.5"):
        check_outside(fixed, "seed 1: ")
    check_outside(ahead)


def test_an_explicit_heading_limit_that_clips_the_expert_is_refused_naming_it():
    states = [(10.0, -1.5, 0.0, 4.5)] * 99 + [(10.0, -1.5, 0.358, 4.5)]
    clipped = fit(states, [layout()] * 100, GateConfig(max_heading=0.35))
    assert clipped.gate.max_heading == 0.35 and clipped.outside == 1
    with pytest.raises(ConfigError, match=r"expert\.gate\.max_heading=0\.35"):
        check_outside(clipped)


@pytest.mark.slow
def test_the_expert_lies_inside_p_on_every_study_conditions_d_bc():
    """P fitted on each condition of the condition study (conf/study/default.yaml) holds the expert's own
    D_BC (its first seed's), at most 0.1 % of its steps outside."""
    import yaml

    from pipeline.base import config as C
    from pipeline.study import SPEC, conditions
    from hgd.protocol import collect_seed_data, fit_gate

    spec = yaml.safe_load(SPEC.read_text())
    for cond in conditions(spec):
        cfg = C.compose(cond["overrides"])
        world, setup, protocol = C.world(cfg), C.expert_setup(cfg), C.protocol(cfg)
        data = collect_seed_data(world, setup, protocol.seed_labels, spec["seeds"][0])
        result = fit_gate(world, setup, data, f"{cond['name']}: ")
        assert result.outside_share <= 1e-3, cond["name"]


# bad config
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: ExpertConfig(nominal_speed=-1.0), "nominal_speed"),
        (lambda: ExpertConfig(lookahead_min=0.0), "lookahead_min"),
        (lambda: ExpertConfig(standoff=math.nan), "standoff"),
        (lambda: ScriptedExpert(W, ExpertConfig(nominal_speed=12.0)), "expert.driver.nominal_speed 12.0 exceeds env.max_speed"),
        (lambda: GateConfig(return_ttc=1.0), "return_ttc"),
        (lambda: GateConfig(return_heading=0.5), "return_heading"),
        (lambda: GateConfig(min_hold=-1.0), "min_hold"),
        (lambda: HumanConfig(reaction_delay=-0.1), "reaction_delay"),
        (lambda: HumanConfig(steering_noise=math.inf), "steering_noise"),
        (lambda: HumanConfig(authority_window=0.0), "authority_window"),
    ],
)
def test_bad_expert_config_names_field(make, field):
    with pytest.raises(ConfigError, match=field):
        make()
