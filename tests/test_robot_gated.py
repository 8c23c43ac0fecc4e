"""Tests of the robot-gated methods (EnsembleDAgger, ThriftyDAgger), the expert-burden
metrics and the test-time fallback controller.

Gate decisions are checked on hand-built inputs (doubts and actions on either side of the
thresholds, a stub novice for the rules on held-out demonstrations); burden, takeovers by cause and
label error on hand-made Records; the fallback on a hand-written doubt sequence and on a real drive;
the methods end to end with run_method on conftest's tiny protocol. ThriftyDAgger's own rules and its
critic: tests/test_thrifty.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import TableNovice, epoch_rollout, stub_seed_data, synthetic_records

from hgd.algorithms.burden import burden, label_error, takeovers_by_cause, training_summary
from hgd.algorithms.gates import CAUSES, Decision, cause_bit
from hgd.algorithms.methods import ALL_METHODS, PAPER_METHODS, REGISTRY, Need, method
from hgd.algorithms.records import Records
from hgd.algorithms.robot import EnsembleDAggerGate, RobotGateConfig, discrepancy, held_out, upper_quantile
from hgd.algorithms.rollout import collect
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import fixed_episodes, summarise
from hgd.evaluation.fallback import (
    BrakeController,
    FallbackGate,
    FallbackPolicy,
    fallback_curves,
    fallback_summary,
)
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ScriptedExpert
from hgd.protocol import (
    MethodSetup,
    ProtocolConfig,
    RunConfig,
    aggregate,
    make_gate,
    run_method,
)
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout
from hgd.world.sim import WeaveSim

WORLD = WorldConfig(road_length=300)
EMPTY = Layout([], WORLD)
STATE = (20.0, 1.5, 0.0, 4.5)
PROTOCOL = ProtocolConfig(seed_labels=300, epochs=2, labels_per_epoch=100, max_steps_per_epoch=3000)
EXPERT = (0.0, 4.5)


def step(gate, doubt: float, novice=(0.0, 4.5), expert=EXPERT, obs=None) -> Decision:
    gate.observe(np.zeros(7) if obs is None else obs, novice, doubt, expert)
    return gate.decide(STATE, EMPTY)


# --------------------------------------------------------------------------
# config
# --------------------------------------------------------------------------


@pytest.mark.parametrize("key, value", [("tau_doubt", 0.0), ("tau_doubt", -1e-3), ("tau_doubt", math.nan),
                                        ("tau_discrepancy", 0.0), ("tau_discrepancy", math.inf),
                                        ("agreement_tolerance", -0.1), ("agreement_tolerance", math.nan),
                                        ("alpha", 0.0), ("alpha", 1.0), ("alpha", 1.5), ("alpha", math.nan),
                                        ("tau_doubt", True), ("risk_takeover", 1.5), ("risk_handback", -0.1),
                                        ("refit_after", -1), ("refit_after", 2.5), ("gamma", 0.0), ("gamma", 1.01),
                                        ("success_horizon", 0), ("critic_learning_rate", 0.0), ("critic_batch", 0),
                                        ("critic_steps", -1), ("critic_steps", 10**7), ("critic_polyak", 1.0),
                                        ("critic_positive_fraction", 1.5), ("novice_episodes", -1),
                                        ("novice_episodes", 5000), ("critic_hidden", ()), ("critic_hidden", (0,)),
                                        ("critic_hidden", (32, 5000)), ("critic_hidden", "32")])
def test_robot_config_refuses_bad_values_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"robot\.{key}"):
        RobotGateConfig(**{key: value})


def test_robot_config_defaults_follow_their_written_rules():
    c = RobotGateConfig()
    assert (c.alpha, c.tau_doubt, c.tau_discrepancy, c.agreement_tolerance) == (0.01, None, None, None)  # the rules
    assert (c.risk_takeover, c.risk_handback, c.refit_after, c.gamma, c.success_horizon) == (0.48, 0.495, 25, 0.9999, 175)
    assert (c.critic_hidden, c.critic_learning_rate, c.critic_positive_fraction, c.novice_episodes) == ((32, 32), 1e-3, 0.1, 10)
    # the reference's schedule: 12,500 steps of batch_size // 2 = 50 rows, Polyak 0.995 every second step
    assert (c.critic_steps, c.critic_batch, c.critic_polyak) == (12_500, 50, 0.995)
    assert c.tail_rows == 50
    assert RobotGateConfig(agreement_tolerance=0.02, critic_hidden=[8]).critic_hidden == (8,)


def test_gates_refuse_bad_thresholds_naming_the_key():
    with pytest.raises(ConfigError, match=r"robot\.tau_doubt"):
        EnsembleDAggerGate(0.0, 0.1)
    with pytest.raises(ConfigError, match=r"robot\.tau_discrepancy"):
        EnsembleDAggerGate(1e-3, math.nan)


# --------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------


def test_registry_keeps_the_paper_methods_and_adds_the_robot_gated_ones():
    assert PAPER_METHODS == ("bc", "dagger", "hgdagger")
    assert ALL_METHODS == ("bc", "dagger", "hgdagger", "ensembledagger", "thriftydagger")
    assert [REGISTRY[m].stream for m in ALL_METHODS] == [1, 2, 3, 4, 5]
    assert not method("ensembledagger").fits_tau and not method("thriftydagger").fits_tau
    assert method("ensembledagger").needs == {Need.FIRST_NOVICE, Need.SEED_DATA}
    assert method("thriftydagger").needs == {Need.HISTORY, Need.FIRST_NOVICE, Need.SEED_DATA, Need.CRITIC}
    for name in PAPER_METHODS:
        assert method(name).needs == frozenset() and method(name).robot_keys == ()
    # each robot-gated method reads its own robot: keys (params.yaml files them under its name)
    assert method("ensembledagger").robot_keys == ("alpha", "tau_doubt", "tau_discrepancy", "tail_rows")
    assert {"alpha", "agreement_tolerance", "risk_takeover", "gamma", "critic_steps", "novice_episodes"} <= set(
        method("thriftydagger").robot_keys)
    assert not {"tau_doubt", "tau_discrepancy", "tail_rows"} & set(method("thriftydagger").robot_keys)
    assert [m for m in ALL_METHODS if method(m).reads_schedule] == ["dagger"]
    # what can make each method's expert take control
    assert {m: method(m).causes for m in ALL_METHODS} == {
        "bc": (), "dagger": ("coin",), "hgdagger": ("person",), "ensembledagger": ("doubt", "discrepancy"),
        "thriftydagger": ("novelty", "risk")}
    assert set(CAUSES) == {c for m in ALL_METHODS for c in method(m).causes}


def test_protocol_methods_lists_known_methods_once():
    assert ProtocolConfig().methods == ALL_METHODS  # the main job compares all five
    assert ProtocolConfig(methods=["hgdagger", "bc"]).methods == ("hgdagger", "bc")
    for bad, message in (([], "at least one"), (["bc", "bc"], "bc more than once"), (["bcc"], "unknown method 'bcc'"),
                         ("bc", "at least one")):
        with pytest.raises(ConfigError, match=f"protocol.methods.*{message}"):
            ProtocolConfig(methods=bad)


def test_robot_gated_gate_without_what_it_reads_is_refused(tiny_world, tiny_setup, tiny_seed_data, tiny_novice):
    with pytest.raises(ConfigError, match=r"'ensembledagger' is robot-gated.*N_1 \(first_novice"):
        make_gate(tiny_world, tiny_setup, MethodSetup("ensembledagger"), 1)
    with pytest.raises(ConfigError, match=r"'ensembledagger' is robot-gated.*N_1 \(first_novice"):
        make_gate(tiny_world, tiny_setup, MethodSetup("ensembledagger"), 1, {Need.SEED_DATA: tiny_seed_data})
    with pytest.raises(ConfigError, match=r"'ensembledagger' is robot-gated.*D_BC \(seed_data"):
        make_gate(tiny_world, tiny_setup, MethodSetup("ensembledagger"), 1, {Need.FIRST_NOVICE: tiny_novice})
    with pytest.raises(ConfigError, match=r"'thriftydagger' is robot-gated.*risk critic"):
        make_gate(tiny_world, tiny_setup, MethodSetup("thriftydagger"), 1,
                  {Need.HISTORY: (), Need.FIRST_NOVICE: tiny_novice, Need.SEED_DATA: tiny_seed_data})


# --------------------------------------------------------------------------
# EnsembleDAgger
# --------------------------------------------------------------------------


def test_discrepancy_is_the_euclidean_norm_of_the_commands():
    assert discrepancy((0.3, 4.0), (0.0, 4.4)) == pytest.approx(0.5)
    assert math.isnan(discrepancy((math.nan, 4.0), (0.0, 4.0)))


def test_ensembledagger_novice_acts_only_when_doubt_and_discrepancy_are_both_low():
    gate = EnsembleDAggerGate(tau_doubt=0.1, tau_discrepancy=0.2)
    assert gate.needs_novice
    gate.reset(0)
    cases = [  # (doubt, novice action, expected expert in control)
        (0.05, (0.1, 4.5), False),  # both below
        (0.1, (0.2, 4.5), False),  # both at the threshold: still the novice
        (0.15, (0.1, 4.5), True),  # doubt above
        (0.05, (0.3, 4.5), True),  # discrepancy above (0.3 > 0.2)
        (0.05, (0.0, 4.8), True),  # discrepancy from the speed (0.3)
        (0.2, (0.5, 4.5), True),  # both above
        (0.05, (0.0, 4.5), False),
        (math.nan, (0.0, 4.5), True),  # no doubt: unsafe
        (0.05, (math.nan, math.nan), True),  # no novice action: unsafe
    ]
    decisions = [step(gate, d, a) for d, a, _ in cases]
    control = [c for _, _, c in cases]
    assert [x.expert_in_control for x in decisions] == control
    # the expert labels every visited state while control goes back and forth (Menda et al.'s DAgger
    # aggregation), and so learns at every step whether their command was executed (as under DAgger)
    assert all(x.labelled for x in decisions) and all(x.attending for x in decisions)
    assert [x.takeover for x in decisions] == [False, False, True, False, False, False, False, True, False]
    doubt, apart = cause_bit("doubt"), cause_bit("discrepancy")
    assert [x.cause for x in decisions] == [0, 0, doubt, 0, 0, 0, 0, doubt, 0]
    gate.reset(1)
    assert step(gate, 0.5).cause == doubt and step(gate, 0.05, (0.0, 4.5)).cause == 0  # reset: a takeover again
    gate.reset(2)
    assert step(gate, 0.05, (0.3, 4.5)).cause == apart
    gate.reset(3)
    assert step(gate, 0.2, (0.5, 4.5)).cause == doubt | apart  # both tests failed: both counted


def test_ensembledagger_decide_needs_observe_every_step():
    gate = EnsembleDAggerGate(0.1, 0.1)
    step(gate, 0.0)
    with pytest.raises(RuntimeError, match="observe"):
        gate.decide(STATE, EMPTY)


def test_upper_quantile_is_the_references_order_statistic():
    values = np.arange(1, 101) / 100.0  # 0.01 .. 1.00
    assert upper_quantile(values, 0.1) == values[int(0.9 * 100)] == 0.91  # sorted(v)[int((1 - a) n)]
    assert upper_quantile(values, 0.01) == values[int((1 - 0.01) * 100)] == 1.0  # the reference's own arithmetic
    assert upper_quantile([3.0, math.nan, 1.0, 2.0], 0.5) == 2.0  # NaNs left out: sorted [1, 2, 3][int(1.5)]
    # EnsembleDAgger's tail: at least 50 of 1,000 rows above (the 51st largest), not alpha's 9
    thousand = np.arange(1, 1001) / 1000.0
    assert upper_quantile(thousand, 0.01, tail=50) == thousand[949] == 0.95
    assert upper_quantile(thousand, 0.2, tail=50) == thousand[800]  # alpha's tail already holds more
    assert upper_quantile(values, 0.01, tail=50) == values[100 - 1 - 10]  # 100 rows: a tenth of them above
    with pytest.raises(DataError):
        upper_quantile([math.nan], 0.1)


def test_ensembledagger_thresholds_are_n1s_order_statistics_on_held_out_demonstrations():
    from hgd.novice.split import held_out_rows

    data, novice = stub_seed_data()
    rows = held_out_rows(50, 0.2, 3)  # the 10 rows N_1's fit held out
    assert len(rows) == 10
    h = held_out(novice, data)
    rows = np.sort(rows)
    assert h.doubts == pytest.approx((rows + 1) / 50, abs=1e-7)  # N_1's doubt on the held-out rows, in order
    expected_gap = np.where(rows % 2 == 0, 0.1, 0.3)
    assert h.discrepancies == pytest.approx(expected_gap, abs=1e-7)
    train = np.setdiff1d(np.arange(50), rows)
    assert h.train_squared.mean() == pytest.approx(np.mean(np.where(train % 2 == 0, 0.01, 0.09)), abs=1e-7)
    config = RobotGateConfig(alpha=0.25)
    gate = EnsembleDAggerGate.from_data(novice, data, config)
    doubts = np.sort((rows + 1) / 50)
    assert gate.tau_doubt == pytest.approx(doubts[int(0.75 * 10)], abs=1e-7)
    assert gate.tau_discrepancy == pytest.approx(np.sort(expected_gap)[7], abs=1e-7)
    fixed = EnsembleDAggerGate.from_data(novice, data, RobotGateConfig(tau_doubt=0.5, tau_discrepancy=0.05))
    assert (fixed.tau_doubt, fixed.tau_discrepancy) == (0.5, 0.05)


# --------------------------------------------------------------------------
# expert burden
# --------------------------------------------------------------------------


def test_burden_of_hand_made_records():
    expert = np.array([0, 1, 1, 0, 0, 1, 1, 1, 1, 0], bool)  # rollout 0: rows 0-4, rollout 1: rows 5-9
    takeover = np.array([0, 1, 0, 0, 0, 0, 0, 0, 0, 0], bool)
    rollout = np.array([0] * 5 + [1] * 5, np.int32)
    r = synthetic_records(10, expert_in_control=expert, takeover=takeover, labelled=expert, rollout=rollout,
                          distance=np.full(10, 50.0, np.float32))
    b = burden(r, 0.1)
    assert b["steps"] == 10 and b["metres"] == 500.0
    assert b["takeovers"] == 1
    assert b["interventions"] == 2  # rows 1-2, and rows 5-8 (begun at the rollout's first step)
    assert b["expert_steps"] == 6 and b["expert_time_s"] == pytest.approx(0.6) and b["expert_share"] == 0.6
    assert b["labels"] == 6
    assert b["mean_intervention_s"] == pytest.approx(0.3)
    # switches: 0->1 at row 1, 1->0 at row 3, (rollout change at row 5 is not one), 1->0 at row 9
    assert b["context_switches"] == 3
    assert b["context_switches_per_km"] == pytest.approx(6.0)


def test_burden_without_steps_or_expert_and_bad_dt():
    b = burden(Records.empty(), 0.1)
    assert b["steps"] == 0 and b["context_switches"] == 0 and math.isnan(b["expert_share"])
    assert math.isnan(b["mean_intervention_s"]) and math.isnan(b["context_switches_per_km"])
    bc = burden(synthetic_records(4, labelled=np.zeros(4, bool), expert_in_control=np.ones(4, bool),
                                  distance=np.ones(4, np.float32)), 0.1)
    assert bc["context_switches"] == 0 and bc["interventions"] == 1 and bc["expert_share"] == 1.0
    with pytest.raises(ConfigError, match="dt"):
        burden(Records.empty(), 0.0)


# --------------------------------------------------------------------------
# the test-time fallback
# --------------------------------------------------------------------------


def test_fallback_takes_over_above_multiple_tau_and_hands_back_below_tau():
    policy = FallbackPolicy(TableNovice(np.zeros((1, 2))), "brake", tau=0.2, multiple=3.0)
    assert (policy.engage, policy.release) == (pytest.approx(0.6), 0.2)
    gate = policy.gate()
    gate.reset(0)
    doubts = [0.1, 0.6, 0.61, 0.5, 0.2, 0.19, 0.5, 0.7, 0.0]
    control = [False, False, True, True, True, False, False, True, False]
    takeover = [False, False, True, False, False, False, False, True, False]
    decisions = [step(gate, d) for d in doubts]
    assert [x.expert_in_control for x in decisions] == control
    assert [x.takeover for x in decisions] == takeover
    assert not any(x.labelled for x in decisions)
    # below 1 x tau: engage and release at the same level
    low = FallbackPolicy(TableNovice(np.zeros((1, 2))), "expert", tau=0.3, multiple=0.5, person=HumanConfig())
    assert low.engage == low.release == pytest.approx(0.15)
    inf = FallbackPolicy(TableNovice(np.zeros((1, 2))), "expert", tau=0.3, multiple=math.inf, person=HumanConfig())
    g = inf.gate()
    assert not any(step(g, d).expert_in_control for d in (0.0, 10.0, 1e30))


def test_fallback_holds_control_for_its_minimum_hold():
    # engage above 0.6, release below 0.2, but not before 3 steps of fallback control
    gate = FallbackPolicy(TableNovice(np.zeros((1, 2))), "brake", tau=0.2, multiple=3.0, hold_s=0.3).gate(dt=0.1)
    assert gate.hold == 3
    gate.reset(0)
    doubts = [0.7, 0.0, 0.0, 0.0, 0.0, 0.9, 0.1, 0.5, 0.5, 0.1]
    control = [True, True, True, False, False, True, True, True, True, False]
    assert [step(gate, d).expert_in_control for d in doubts] == control
    # a hold of 0.25 s at 10 Hz rounds up to 3 steps; no hold releases on the next step
    assert FallbackPolicy(TableNovice(np.zeros((1, 2))), "brake", 0.2, 3.0, hold_s=0.25).gate(0.1).hold == 3
    assert FallbackPolicy(TableNovice(np.zeros((1, 2))), "brake", 0.2, 3.0).gate(0.1).hold == 0
    with pytest.raises(ConfigError, match="hold_s"):
        FallbackPolicy(TableNovice(np.zeros((1, 2))), "brake", 0.2, 3.0, hold_s=-1.0)


def test_fallback_refuses_bad_settings_naming_them():
    novice = TableNovice(np.zeros((1, 2)))
    for key, kwargs in (("tau", dict(tau=0.0, multiple=1.0)), ("tau", dict(tau=math.nan, multiple=1.0)),
                        ("tau", dict(tau=math.inf, multiple=1.0)), ("multiple", dict(tau=0.1, multiple=-1.0)),
                        ("multiple", dict(tau=0.1, multiple=math.nan))):
        with pytest.raises(ConfigError, match=key):
            FallbackPolicy(novice, "brake", **kwargs)
    with pytest.raises(ConfigError, match="unknown fallback 'stop'"):
        FallbackPolicy(novice, "stop", 0.1, 1.0)
    with pytest.raises(ConfigError, match="act_and_doubt"):
        FallbackPolicy(object(), "brake", 0.1, 1.0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="expert fallback needs person, .* got NoneType"):
        FallbackPolicy(novice, "expert", 0.1, 1.0)  # the library has no preset person to fall back on
    with pytest.raises(ConfigError, match="release"):
        FallbackGate(0.1, 0.2)


def test_brake_controller_steers_to_the_lane_centre_and_stops():
    brake = BrakeController(WORLD)
    left = WORLD.lane_center(0)
    steer, speed = brake.act((10.0, left - 0.5, 0.0, 4.0), EMPTY)
    assert speed == 0.0 and steer > 0  # right of the left lane's centre: steer left (+)
    assert brake.act((10.0, left, 0.0, 4.0), EMPTY) == (0.0, 0.0)


class YDoubtNovice:
    """Steers left; its doubt is the distance |y - y_right| from the right lane's centre: it grows
    as the car leaves that lane."""

    CENTRE = WORLD.lane_center(1)

    def act_and_doubt(self, obs: np.ndarray):
        return np.array([0.1, 4.5]), abs(float(obs[0]) - self.CENTRE)


@pytest.mark.parametrize("fallback", ["brake", "expert"])
def test_fallback_drive_engages_exactly_when_doubt_crosses_the_levels(fallback, ideal_human):
    episodes = fixed_episodes(WORLD, EvalConfig(starts="nominal"), 2, seed=3, total_samples=300)
    episodes = [e._replace(start=(e.start[0], WORLD.lane_center(1), 0.0, 4.5)) for e in episodes]  # right lane, y < 0
    tau = 0.5
    policy = FallbackPolicy(YDoubtNovice(), fallback, tau, 2.0, person=ideal_human)
    records = policy.drive(WORLD, episodes)
    doubt = np.abs(records.obs[:, 0].astype(np.float64) - YDoubtNovice.CENTRE)
    assert np.allclose(records.doubt, doubt, atol=1e-6)
    # replay the hysteresis on the recorded doubts, per drive
    expected = np.zeros(len(records), bool)
    for j in np.unique(records.rollout):
        on = False
        for i in np.flatnonzero(records.rollout == j):
            on = (records.doubt[i] > 1.0) if not on else not (records.doubt[i] < 0.5)
            expected[i] = on
    assert (records.expert_in_control == expected).all() and expected.any() and not expected.all()
    assert not records.labelled.any()
    # the fallback's commands are what ran when it drove
    if fallback == "brake":
        assert (records.expert_action[records.expert_in_control, 1] == 0.0).all()
    summary = fallback_summary(records, WORLD, EvalConfig(), episodes)
    assert summary["fallback_share"] == pytest.approx(expected.mean())
    assert summary["engagements"] == int(records.takeover.sum())
    for key, value in summarise(records, WORLD, EvalConfig(), episodes).items():
        assert summary[key] == value or (math.isnan(value) and math.isnan(summary[key]))


def test_fallback_curve_one_summary_per_multiple(tiny_world, tiny_novice):
    episodes = fixed_episodes(tiny_world, EvalConfig(starts="nominal"), 1, seed=1, total_samples=120)
    tau = 1e-3
    curves = fallback_curves(tiny_novice, tiny_world, episodes, EvalConfig(), tau, (0.33, 1.0, math.inf), ("brake",))
    assert list(curves) == ["brake"]
    curve = curves["brake"]
    assert [p["multiple"] for p in curve] == [0.33, 1.0, math.inf]
    assert curve[0]["engage"] == pytest.approx(0.33e-3) and curve[1]["release"] == pytest.approx(1e-3)
    assert curve[-1]["fallback_share"] == 0.0 and curve[-1]["engagements"] == 0  # never engages: the novice alone
    shares = [p["fallback_share"] for p in curve]
    assert shares[0] >= shares[1] >= shares[2]
    for p in curve:
        assert {"collisions", "departures", "stalls", "progress", "fallback_share"} <= set(p)
    with pytest.raises(ConfigError):
        fallback_curves(tiny_novice, tiny_world, episodes, EvalConfig(), tau, ())


# --------------------------------------------------------------------------
# the rollout loop and the protocol
# --------------------------------------------------------------------------


def test_collect_shows_robot_gates_the_steps_doubt_and_actions():
    """With the thresholds of the gate, the recorded rows must reproduce its decisions."""
    gate = EnsembleDAggerGate(tau_doubt=0.5, tau_discrepancy=0.2)
    expert = SimulatedHuman(ScriptedExpert(WORLD), HumanConfig(), WORLD.dt)
    r = collect(WeaveSim(world=WORLD), expert, gate, YDoubtNovice(), labels=200, max_steps=2000, seed=2, epoch=1)
    d = np.linalg.norm(r.novice_action.astype(np.float64) - r.expert_action, axis=1)
    safe = (r.doubt <= 0.5) & (d <= 0.2 + 1e-6)
    assert (r.expert_in_control == ~safe).all()
    assert r.labelled.all() and len(r) == 200  # every visited state is a label: the budget counts them all


SMALL_CRITIC = RobotGateConfig(critic_steps=40, critic_batch=64, novice_episodes=2)  # seconds, not minutes


@pytest.fixture(scope="module")
def robot_runs(tiny_world, tiny_setup, tiny_ensemble, tiny_seed_data, tiny_novice, tiny_seed):
    run = RunConfig(tiny_world, tiny_setup, PROTOCOL, tiny_seed, tiny_ensemble)
    return {name: run_method(run, MethodSetup(name, robot=SMALL_CRITIC), tiny_seed_data, tiny_novice)
            for name in ("ensembledagger", "thriftydagger")}


@pytest.mark.parametrize("name", ["ensembledagger", "thriftydagger"])
def test_run_method_end_to_end(name, robot_runs, tiny_world, tiny_setup, tiny_seed, tiny_seed_data, tiny_novice):
    run = robot_runs[name]
    assert run.method == name and len(run.novices) == PROTOCOL.epochs + 1 and run.threshold is None
    causes = method(name).causes
    for i, rollout in enumerate(run.rollouts, start=1):
        assert (rollout.epoch == i).all()
        if name == "ensembledagger":  # every visited state labelled, whoever drove
            assert rollout.labelled.all() and len(rollout) == rollout.n_labels
        else:
            assert (rollout.labelled == rollout.expert_in_control).all()
        assert rollout.n_labels == PROTOCOL.labels_per_epoch or len(rollout) == PROTOCOL.max_steps_per_epoch
        # every run of expert control starts with a takeover, with its cause (EnsembleDAgger: only there;
        # ThriftyDAgger also where the novice, handed back the step before, asks again at once)
        first = np.concatenate(([True], np.diff(rollout.rollout) != 0))
        before = np.concatenate(([False], rollout.expert_in_control[:-1])) & ~first
        starts = rollout.expert_in_control & ~before
        assert (rollout.takeover[starts]).all() and not (rollout.takeover & ~rollout.expert_in_control).any()
        if name == "ensembledagger":
            assert (rollout.takeover == starts).all()
        assert (rollout.cause[~rollout.takeover] == 0).all() and (rollout.cause[rollout.takeover] != 0).all()
        allowed = sum(cause_bit(c) for c in causes)
        assert not (rollout.cause & ~np.uint8(allowed)).any()
        b = burden(rollout, tiny_world.dt)
        assert b["labels"] == rollout.n_labels and b["takeovers"] == int(rollout.takeover.sum())
        assert sum(takeovers_by_cause(rollout, causes).values()) >= b["takeovers"]
        # the ideal expert's action at every step; ThriftyDAgger's Q_R at every step
        assert np.isfinite(rollout.ideal_action).all()
        assert np.isfinite(rollout.safety).all() == (name == "thriftydagger")
    assert run.label_counts == [tiny_seed_data.n_labels + sum(r.n_labels for r in run.rollouts[:k])
                                for k in range(PROTOCOL.epochs + 1)]
    if name == "ensembledagger":  # the same epoch again (its roads, N_i and N_1 with D_BC) gives the same rows
        again = epoch_rollout(tiny_world, tiny_setup, MethodSetup(name, robot=SMALL_CRITIC), run.novices[1], 2,
                              labels=PROTOCOL.labels_per_epoch, max_steps=PROTOCOL.max_steps_per_epoch, seed=tiny_seed,
                              inputs={Need.FIRST_NOVICE: tiny_novice, Need.SEED_DATA: tiny_seed_data})
        assert again.to_bytes() == run.rollouts[1].to_bytes()


def test_training_summary_counts_takeovers_by_cause_and_the_label_error():
    n = 6
    cause = np.array([cause_bit("doubt"), 0, cause_bit("doubt") | cause_bit("discrepancy"), 0, 0, 0], np.uint8)
    takeover = cause != 0
    labels = np.array([[0.1, 4.5], [0.2, 4.5], [-0.1, 4.5], [0.0, 4.5], [0.3, 4.5], [0.0, 4.5]], np.float32)
    ideal = np.array([[0.0, 4.5], [0.25, 4.5], [-0.1, 4.5], [np.nan, np.nan], [0.0, 4.5], [0.0, 4.5]], np.float32)
    labelled = np.array([1, 1, 1, 1, 0, 1], bool)
    r = synthetic_records(n, cause=cause, takeover=takeover, expert_action=labels, ideal_action=ideal,
                          labelled=labelled, expert_in_control=labelled)
    assert takeovers_by_cause(r, ("doubt", "discrepancy")) == {"doubt": 2, "discrepancy": 1}
    # |0.1 - 0| + |0.2 - 0.25| + 0 + (NaN: left out) + (row 4 unlabelled) + 0, over the 4 labelled rows with both
    assert label_error(r) == pytest.approx((0.1 + 0.05 + 0 + 0) / 4, abs=1e-6)
    summary = training_summary(r, 0.1, ("doubt", "discrepancy"))
    assert summary["takeovers_by_cause"] == {"doubt": 2, "discrepancy": 1} and summary["takeovers"] == 2
    assert math.isnan(label_error(synthetic_records(2, ideal_action=np.full((2, 2), np.nan))))  # none recorded
    assert training_summary(r, 0.1)["takeovers_by_cause"] == {}  # BC: no cause applies


# --------------------------------------------------------------------------
# the report's sections beyond the paper
# --------------------------------------------------------------------------


def _s(*per_seed):
    from hgd.evaluation.stats import seed_summary

    return seed_summary(list(per_seed), nonnegative=True)


def test_report_sets_each_robot_method_against_hg_dagger_with_paired_verdicts():
    from pipeline.reporting.beyond import fallback_section, robot_section

    final = lambda c, p: {"collision_rate": _s(*c), "departure_rate": _s(0, 0, 0), "stall_rate": _s(0, 0, 0),  # noqa: E731
                          "progress": _s(*p)}
    training = {"labels": _s(10, 20, 30), "expert_share": _s(0.1, 0.2, 0.3), "context_switches_per_km": _s(1, 2, 3)}
    results = {"methods": {
        "hgdagger": {"final": final((0.0, 0.0, 0.0), (0.9, 0.91, 0.92)), "training": training},
        # collisions higher in every seed by 0.01-0.012; progress lower by 0.4-0.42
        "ensembledagger": {"final": final((0.01, 0.011, 0.012), (0.5, 0.5, 0.5)), "training": training},
    }}
    text = "\n".join(robot_section(results))
    assert "| EnsembleDAgger |" in text and "| HG-DAgger |" in text
    line = next(x for x in text.splitlines() if x.startswith("- **EnsembleDAgger − HG-DAgger**"))
    assert "collisions /m higher (0.011 [" in line and "progress lower (-0.41 [" in line
    assert "departures /m the same in every seed" in line and "labels the same in every seed" in line
    assert robot_section({"methods": {"hgdagger": results["methods"]["hgdagger"]}}) == []  # no robot method: no section
    # no fallback evaluated although HG-DAgger ran: the section says why; without a method that learns tau: none
    assert "Not evaluated: a training seed has no learned τ" in "\n".join(fallback_section(results, None))
    assert fallback_section({"methods": {"ensembledagger": results["methods"]["ensembledagger"]}}, None) == []

    point = {"collision_rate": _s(0, 0, 0), "departure_rate": _s(0, 0, 0), "stall_rate": _s(0, 0, 0),
             "progress": _s(0.9, 0.9, 0.9), "fallback_share": _s(0.1, 0.1, 0.1)}
    results["methods"]["ensembledagger"]["fallback"] = {
        "tau_multiple": 1.0, "hold_s": 1.0,
        "expert": {"at_multiple": point, "curve": [{"multiple": 1.0, **point}]},
        "brake": {"at_multiple": {**point, "progress": _s(0.1, 0.1, 0.1)}, "curve": [{"multiple": 1.0, **point}]}}
    text = "\n".join(fallback_section(results, "fallback.png"))
    assert text.count("| EnsembleDAgger |") == 3  # alone, brake, expert
    line = next(x for x in text.splitlines() if x.startswith("- **EnsembleDAgger**"))
    assert "with the expert fallback collisions /m lower (-0.011 [" in line
    assert "progress higher (0.4 [" in line  # expert fallback: 0.9 against 0.5 alone
    assert "![Fallback against the tau multiple](fallback.png)" in text and "*Figure 6." in text
