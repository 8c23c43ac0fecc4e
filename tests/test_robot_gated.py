"""Tests of the robot-gated methods (EnsembleDAgger, ThriftyDAgger-style), the expert-burden
metrics and the test-time fallback controller.

Gate decisions are checked on hand-built inputs (doubts and actions on either side of the
thresholds, a hand-made doubt array for the novelty quantile, a stub risk model); burden on a
hand-made Records; the fallback on a hand-written doubt sequence and on a real drive; the methods
end to end with run_method on conftest's tiny protocol.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import synthetic_records

from hgd.algorithms.burden import burden
from hgd.algorithms.gates import (
    Decision,
    EnsembleDAggerGate,
    RobotGateConfig,
    ThriftyDAggerGate,
    discrepancy,
    novelty_threshold,
)
from hgd.algorithms.methods import ALL_METHODS, PAPER_METHODS, REGISTRY, Need, method
from hgd.algorithms.records import Records
from hgd.algorithms.risk import RiskModel, failure_labels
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
    aggregate,
    make_gate,
    rollout_epoch,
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
                                        ("risk_horizon_s", 0.0), ("agreement_tolerance", -0.1),
                                        ("agreement_tolerance", math.nan), ("alpha", 0.0), ("alpha", 1.0),
                                        ("alpha", 1.5), ("alpha", math.nan), ("tau_doubt", True)])
def test_robot_config_refuses_bad_values_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"robot\.{key}"):
        RobotGateConfig(**{key: value})


def test_robot_config_defaults_are_valid_and_agreement_may_be_learned():
    c = RobotGateConfig()
    assert (c.tau_doubt, c.tau_discrepancy, c.alpha, c.risk_horizon_s, c.agreement_tolerance) == (0.01, 0.05, 0.01, 2.5,
                                                                                                   None)
    assert RobotGateConfig(agreement_tolerance=0.02).agreement_tolerance == 0.02


def test_gates_refuse_bad_thresholds_naming_the_key():
    with pytest.raises(ConfigError, match=r"robot\.tau_doubt"):
        EnsembleDAggerGate(0.0, 0.1)
    with pytest.raises(ConfigError, match=r"robot\.tau_discrepancy"):
        EnsembleDAggerGate(1e-3, math.nan)
    with pytest.raises(ConfigError, match=r"robot\.agreement_tolerance"):
        ThriftyDAggerGate(0.5, -1.0)
    with pytest.raises(ConfigError, match=r"novelty threshold"):
        ThriftyDAggerGate(0.0, 0.1)


# --------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------


def test_registry_keeps_the_paper_methods_and_adds_the_robot_gated_ones():
    assert PAPER_METHODS == ("bc", "dagger", "hgdagger")
    assert ALL_METHODS == ("bc", "dagger", "hgdagger", "ensembledagger", "thriftydagger")
    assert [REGISTRY[m].stream for m in ALL_METHODS] == [1, 2, 3, 4, 5]
    assert not method("ensembledagger").fits_tau and not method("thriftydagger").fits_tau
    assert Need.NOVICE in method("ensembledagger").needs
    assert {Need.NOVICE, Need.DATASET, Need.HISTORY} <= method("thriftydagger").needs
    for name in PAPER_METHODS:
        assert method(name).needs == frozenset() and method(name).robot_keys == ()
    # each robot-gated method reads its own robot: keys (params.yaml files them under its name)
    assert method("ensembledagger").robot_keys == ("tau_doubt", "tau_discrepancy")
    assert set(method("thriftydagger").robot_keys) == {"alpha", "risk_horizon_s", "agreement_tolerance"}
    assert [m for m in ALL_METHODS if method(m).reads_schedule] == ["dagger"]


def test_protocol_methods_lists_known_methods_once():
    assert ProtocolConfig().methods == ALL_METHODS  # the main job compares all five
    assert ProtocolConfig(methods=["hgdagger", "bc"]).methods == ("hgdagger", "bc")
    for bad, message in (([], "at least one"), (["bc", "bc"], "bc more than once"), (["bcc"], "unknown method 'bcc'"),
                         ("bc", "at least one")):
        with pytest.raises(ConfigError, match=f"protocol.methods.*{message}"):
            ProtocolConfig(methods=bad)


def test_robot_gated_gate_without_a_novice_is_refused(tiny_world, tiny_setup, tiny_seed_data, tiny_novice):
    with pytest.raises(ConfigError, match=r"'ensembledagger' is robot-gated.*novice"):
        make_gate(tiny_world, MethodSetup("ensembledagger"), 1, tiny_setup)
    with pytest.raises(ConfigError, match=r"'thriftydagger' is robot-gated.*novice"):
        rollout_epoch(tiny_world, tiny_setup, MethodSetup("thriftydagger"), None, 1, labels=10, max_steps=10, seed=0,
                      dataset=tiny_seed_data)
    with pytest.raises(ConfigError, match=r"'thriftydagger' is robot-gated.*dataset"):
        make_gate(tiny_world, MethodSetup("thriftydagger"), 1, tiny_setup, novice=tiny_novice)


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
    assert [x.labelled for x in decisions] == control  # only the expert's steps are labelled
    assert all(x.attending for x in decisions)  # the discrepancy test needs pi_H at every step
    assert [x.takeover for x in decisions] == [False, False, True, False, False, False, False, True, False]
    gate.reset(1)
    assert step(gate, 0.5).takeover  # reset: the expert was not in control before


def test_ensembledagger_decide_needs_observe_every_step():
    gate = EnsembleDAggerGate(0.1, 0.1)
    step(gate, 0.0)
    with pytest.raises(RuntimeError, match="observe"):
        gate.decide(STATE, EMPTY)


# --------------------------------------------------------------------------
# ThriftyDAgger
# --------------------------------------------------------------------------


def test_novelty_threshold_is_the_upper_alpha_quantile():
    doubts = np.arange(1, 101) / 100.0  # 0.01 .. 1.00
    assert novelty_threshold(doubts, 0.1) == pytest.approx(0.901)  # linear: 0.90 + 0.1 * (0.91 - 0.90)
    assert novelty_threshold(doubts, 0.5) == pytest.approx(0.505)
    assert np.mean(doubts > novelty_threshold(doubts, 0.1)) == pytest.approx(0.1)
    assert novelty_threshold([3.0, math.nan, 1.0, 2.0], 0.5) == 2.0  # NaNs left out
    with pytest.raises(ConfigError):
        novelty_threshold([math.nan], 0.1)


class StubRisk:
    """Risk = the observation's first feature."""

    def predict_one(self, obs: np.ndarray) -> float:
        return float(obs[0])


def test_thriftydagger_asks_for_help_on_novelty_or_risk_and_hands_back_on_agreement():
    gate = ThriftyDAggerGate(novelty_threshold=0.5, agreement_tolerance=0.1, risk=StubRisk(), risk_takeover=0.8,
                             risk_handback=0.3)
    gate.reset(0)
    risk = lambda r: np.array([r, 0, 0, 0, 0, 0, 0], float)  # noqa: E731
    near, far = (0.05, 4.5), (0.3, 4.5)  # discrepancy 0.05 (agrees) and 0.3 (does not)
    seq = [  # (doubt, risk, novice action, expected in control, takeover)
        (0.4, 0.5, near, False, False),  # familiar, risk below 0.8
        (0.6, 0.1, near, True, True),  # novel: takeover
        (0.1, 0.1, far, True, False),  # disagree: the expert keeps control
        (0.1, 0.5, near, True, False),  # agree but risk 0.5 > 0.3
        (0.6, 0.1, near, True, False),  # agree, low risk, but novel
        (0.1, 0.3, near, False, False),  # agree, risk at 0.3, familiar: hand back (the novice acts)
        (0.1, 0.9, near, True, True),  # risk 0.9 > 0.8: takeover on risk alone
        (0.1, 0.0, near, False, False),  # hand back
        (0.5, 0.8, far, False, False),  # at both take-over thresholds: not above, the novice drives on
        (math.nan, 0.0, near, True, True),  # a NaN doubt counts as novel
    ]
    decisions = [step(gate, d, a, obs=risk(r)) for d, r, a, _, _ in seq]
    assert [x.expert_in_control for x in decisions] == [s[3] for s in seq]
    assert [x.takeover for x in decisions] == [s[4] for s in seq]
    assert [x.labelled for x in decisions] == [s[3] for s in seq]
    assert [x.attending for x in decisions] == [s[3] for s in seq]


def test_thriftydagger_without_a_risk_model_uses_novelty_only():
    gate = ThriftyDAggerGate(0.5, 0.1)
    gate.reset(0)
    assert gate.risk_of(np.full(7, 99.0)) == 0.0
    assert not step(gate, 0.5).expert_in_control
    assert step(gate, 0.51).takeover


class TableNovice:
    """act_and_doubt on a batch: action = the label column given, doubt = obs[:, 0]."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions = actions

    def act_and_doubt(self, obs: np.ndarray):
        return self.actions, np.asarray(obs, np.float64)[:, 0]


def test_thriftydagger_from_data_fits_its_thresholds_on_D_and_the_history():
    n = 100
    obs = np.zeros((n, 7), np.float32)
    obs[:, 0] = np.arange(1, n + 1) / 100.0  # the stub's doubt
    labels = np.tile(np.float32([0.0, 4.5]), (n, 1))
    actions = labels.astype(np.float64).copy()
    actions[:, 0] = np.where(np.arange(n) % 2 == 0, 0.1, 0.3)  # discrepancies 0.1 and 0.3: mean 0.2
    dataset = synthetic_records(n, obs=obs, expert_action=labels, labelled=np.ones(n, bool))
    config = RobotGateConfig(alpha=0.1)
    gate = ThriftyDAggerGate.from_data(TableNovice(actions), dataset, (), config, WORLD.dt)
    assert gate.novelty_threshold == pytest.approx(0.901)
    assert gate.agreement_tolerance == pytest.approx(0.2, rel=1e-6)
    assert gate.risk is None and gate.risk_takeover == math.inf
    # a fixed tolerance is taken as given
    given = RobotGateConfig(alpha=0.1, agreement_tolerance=0.05)
    fixed = ThriftyDAggerGate.from_data(TableNovice(actions), dataset, (), given, WORLD.dt)
    assert fixed.agreement_tolerance == 0.05
    # with a history: a risk model from its outcomes; take over above the (1 - alpha) quantile of its
    # estimates on the novice-driven rows, hand back below their median
    history = [risky_history()]
    gate = ThriftyDAggerGate.from_data(TableNovice(actions), dataset, history, config, WORLD.dt)
    assert isinstance(gate.risk, RiskModel) and 0 < gate.risk.positives < gate.risk.rows
    past = history[0]
    own = gate.risk.predict(past.obs[~past.expert_in_control])
    assert gate.risk_takeover == pytest.approx(np.quantile(own, 0.9))
    assert gate.risk_handback == pytest.approx(np.median(own))


def risky_history(n: int = 400, seed: int = 0) -> Records:
    """One rollout where a failure follows whenever obs[5] (the left gap) is small."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 7)).astype(np.float32)
    obs[:, 5] = rng.uniform(0, 30, n)
    collision = obs[:, 5] < 3.0
    return synthetic_records(n, labelled=np.zeros(n, bool), obs=obs, collision_start=collision,
                             expert_in_control=np.arange(n) % 5 == 0,
                             distance=np.full(n, 0.45, np.float32))


# --------------------------------------------------------------------------
# the risk model
# --------------------------------------------------------------------------


def test_failure_labels_look_ahead_within_the_rollout_only():
    n = 10
    collision = np.zeros(n, bool)
    collision[3] = True
    off = np.zeros(n, bool)
    off[9] = True
    rollout = np.array([0] * 6 + [1] * 4, np.int32)
    r = synthetic_records(n, labelled=np.zeros(n, bool), collision_start=collision, off_road=off, rollout=rollout)
    assert failure_labels(r, 1).tolist() == [False, False, False, True, False, False, False, False, False, True]
    assert failure_labels(r, 3).tolist() == [False, True, True, True, False, False, False, True, True, True]
    # a failure in rollout 1 does not reach back into rollout 0
    assert not failure_labels(r, 10)[4:6].any()
    with pytest.raises(DataError):
        failure_labels(r, 0)


def test_risk_model_ranks_failures_and_agrees_between_its_batch_and_one_step_paths():
    past = risky_history(2000)
    model = RiskModel.fit(past.obs, past.collision_start)
    risk = model.predict(past.obs)
    assert risk[past.collision_start].mean() > 0.5 > risk[~past.collision_start].mean()
    for o, p in zip(past.obs[:20], risk[:20]):
        assert model.predict_one(o) == pytest.approx(p, rel=1e-9, abs=1e-12)
    # one class only: the constant smoothed rate
    flat = RiskModel.fit(past.obs, np.zeros(len(past), bool))
    assert flat.predict(past.obs[:3]) == pytest.approx(0.5 / (len(past) + 1))
    with pytest.raises(DataError):
        RiskModel.fit(np.zeros((3, 7)), np.zeros(4))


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
    assert (r.labelled == r.expert_in_control).all()


@pytest.fixture(scope="module")
def robot_runs(tiny_world, tiny_setup, tiny_ensemble, tiny_seed_data, tiny_novice, tiny_seed):
    return {name: run_method(tiny_world, tiny_setup, MethodSetup(name), PROTOCOL, tiny_ensemble, tiny_seed_data,
                             tiny_novice, tiny_seed) for name in ("ensembledagger", "thriftydagger")}


@pytest.mark.parametrize("name", ["ensembledagger", "thriftydagger"])
def test_run_method_end_to_end(name, robot_runs, tiny_world, tiny_setup, tiny_seed, tiny_seed_data):
    run = robot_runs[name]
    assert run.method == name and len(run.novices) == PROTOCOL.epochs + 1 and run.threshold is None
    for i, rollout in enumerate(run.rollouts, start=1):
        assert (rollout.epoch == i).all()
        assert (rollout.labelled == rollout.expert_in_control).all()
        assert rollout.n_labels == PROTOCOL.labels_per_epoch or len(rollout) == PROTOCOL.max_steps_per_epoch
        # a takeover is exactly a step where control passes to the expert within a rollout
        first = np.concatenate(([True], np.diff(rollout.rollout) != 0))
        before = np.concatenate(([False], rollout.expert_in_control[:-1])) & ~first
        assert (rollout.takeover == (rollout.expert_in_control & ~before)).all()
        b = burden(rollout, tiny_world.dt)
        assert b["labels"] == rollout.n_labels and b["takeovers"] == int(rollout.takeover.sum())
    assert run.label_counts == [tiny_seed_data.n_labels + sum(r.n_labels for r in run.rollouts[:k])
                                for k in range(PROTOCOL.epochs + 1)]
    # the same epoch again (its roads, N_i, D and the history) gives the same rows
    again = rollout_epoch(tiny_world, tiny_setup, MethodSetup(name), run.novices[1], 2,
                          labels=PROTOCOL.labels_per_epoch, max_steps=PROTOCOL.max_steps_per_epoch, seed=tiny_seed,
                          dataset=dataset_after(tiny_seed_data, run.rollouts[:1]), history=run.rollouts[:1])
    assert len(again) == len(run.rollouts[1]) and (again.expert_in_control == run.rollouts[1].expert_in_control).all()


def dataset_after(seed_data: Records, rollouts) -> Records:
    return aggregate([seed_data, *rollouts])


def test_thriftydagger_epoch_two_reads_the_first_epochs_outcomes(robot_runs, tiny_world, tiny_setup, tiny_seed_data):
    run = robot_runs["thriftydagger"]
    first = make_gate(tiny_world, MethodSetup("thriftydagger"), 1, tiny_setup, novice=run.novices[0],
                      dataset=tiny_seed_data)
    assert first.risk is None  # type: ignore[attr-defined]
    second = make_gate(tiny_world, MethodSetup("thriftydagger"), 2, tiny_setup, novice=run.novices[1],
                       dataset=dataset_after(tiny_seed_data, run.rollouts[:1]), history=run.rollouts[:1])
    assert isinstance(second.risk, RiskModel)  # type: ignore[attr-defined]
    assert second.risk.rows == len(run.rollouts[0])  # type: ignore[attr-defined]


# --------------------------------------------------------------------------
# the report's sections beyond the paper
# --------------------------------------------------------------------------


def _s(*per_seed):
    from hgd.evaluation.stats import seed_summary

    return seed_summary(list(per_seed), nonnegative=True)


def test_report_sets_each_robot_method_against_hg_dagger_with_paired_verdicts():
    from pipeline.report_beyond import fallback_section, robot_section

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
