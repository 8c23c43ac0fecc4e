"""ThriftyDAgger as its reference code (ryanhoque/thriftydagger): each rule on a hand-built sequence.

The TD target on a hand-computed two-step example and the transitions' success rule; the critic's
training (deterministic, its targets carried over) and checkpoint (read without pickle); the
novelty and risk thresholds after each episode, and their replay from the records; each take-over
and hand-back case, the hand-back step labelled with the expert acting; the critic stage end to end.
"""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest
from conftest import stub_seed_data, synthetic_records

from hgd.algorithms.critic import RiskCritic, Transitions, td_target, transitions
from hgd.algorithms.critic_training import Adam, batches, init_params, loss_and_gradient, train_critic
from hgd.algorithms.gates import cause_bit
from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.thrifty import (
    ThriftyDAggerGate,
    Thresholds,
    first_thresholds,
    novice_mode,
    refit,
    replay,
    segment_ends,
    threshold_refits,
)
from hgd.errors import CheckpointError, ConfigError
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

WORLD = WorldConfig(road_length=300)
EMPTY = Layout([], WORLD)
STATE = (20.0, 1.5, 0.0, 4.5)
NOVELTY, RISK = cause_bit("novelty"), cause_bit("risk")


# --------------------------------------------------------------------------
# the TD target and the transitions
# --------------------------------------------------------------------------


def test_td_target_on_a_hand_computed_two_step_example():
    # o0 -a0-> o1 (reward 0, not done), o1 -a1-> success (reward 1, done); the target critics say
    # Q1'(o1, pi(o1)) = 0.8, Q2' = 0.6 and, at the terminal step's next state, 0.3 and 0.9
    reward, done = np.array([0.0, 1.0]), np.array([0.0, 1.0])
    q1, q2 = np.array([0.8, 0.3]), np.array([0.6, 0.9])
    y = td_target(reward, done, q1, q2, 0.9)
    assert y.tolist() == pytest.approx([0.9 * 0.6, 1.0])  # 0 + 0.9 * min(0.8, 0.6); 1 + 0.9 * 0 * ...
    torch = pytest.importorskip("torch")
    t = td_target(torch.tensor(reward), torch.tensor(done), torch.tensor(q1), torch.tensor(q2), 0.9)
    assert t.tolist() == pytest.approx(y.tolist())


def test_transitions_follow_the_success_rule():
    # rollout 0: 7 steps, a collision at step 2, a segment's end at step 4 (horizon 5), cut by the budget
    # after step 6; rollout 1: 3 steps, the road's end after step 2
    n = 10
    obs = np.arange(n, dtype=np.float32)[:, None] * np.ones((1, 7), np.float32)
    collision = np.zeros(n, bool)
    collision[2] = True
    terminated = np.zeros(n, bool)
    terminated[9] = True
    rollout = np.array([0] * 7 + [1] * 3, np.int32)
    executed = np.tile(np.float32([0.1, 4.5]), (n, 1))
    r = synthetic_records(n, obs=obs, collision_start=collision, terminated=terminated, rollout=rollout,
                          executed_action=executed)
    t = transitions(r, horizon=5)
    kept = [0, 1, 2, 3, 4, 5, 7, 8, 9]  # row 6 is rollout 0's last: cut by the budget, left out
    assert t.obs[:, 0].tolist() == kept
    assert t.reward.tolist() == [0, 0, 0, 0, 1, 0, 0, 0, 1]  # step 4: 5 steps without failure; row 9: the road's end
    assert t.done.tolist() == [0, 0, 1, 0, 1, 0, 0, 0, 1]  # row 2: the collision, a terminal failure
    assert t.next_obs[:, 0].tolist() == [1, 2, 2, 4, 4, 6, 8, 9, 9]  # o_{t+1}; o_t itself where done
    assert (t.act == executed[kept]).all()
    # the time limit ends a segment too; an off-road step is a failure
    r2 = synthetic_records(2, truncated=np.array([0, 1], bool), off_road=np.array([1, 0], bool))
    t2 = transitions(r2, horizon=100)
    assert t2.reward.tolist() == [0, 1] and t2.done.tolist() == [1, 1]


# --------------------------------------------------------------------------
# the critic: training and checkpoint
# --------------------------------------------------------------------------


def chain(n: int = 400, seed: int = 0) -> Transitions:
    """States x in [0, 1] (obs[0]); a step from x > 0.9 is a failure, x < 0.1 a success, else it moves on."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, n).astype(np.float32)
    obs = np.zeros((n, 7), np.float32)
    obs[:, 0] = x
    nxt = obs.copy()
    nxt[:, 0] = np.clip(x + rng.normal(0, 0.05, n), 0, 1)
    success, failure = x < 0.1, x > 0.9
    return Transitions(obs, np.zeros((n, 2), np.float32), nxt, success.astype(np.float32),
                       (success | failure).astype(np.float32))


SMALL = RobotGateConfig(critic_hidden=(16,), critic_batch=64, critic_steps=300, gamma=0.9, critic_learning_rate=0.01)


def test_critic_learns_success_and_failure_deterministically():
    data = chain()
    critic, _ = train_critic(data, data.act, SMALL, seed=5)
    again, _ = train_critic(data, data.act, SMALL, seed=5)
    assert critic.to_bytes() == again.to_bytes()  # same data, config and seed: the same bytes
    q = critic.safety(data.obs, data.act)
    assert q[data.obs[:, 0] < 0.1].mean() > 0.7 > 0.3 > q[data.obs[:, 0] > 0.9].mean()
    # the per-step path agrees with the batch
    for o, a, v in zip(data.obs[:10], data.act[:10], q[:10]):
        assert critic.safety_one(o, a) == pytest.approx(v, rel=1e-5)
    assert math.isnan(critic.safety_one(data.obs[0], np.array([np.nan, 0.0])))
    assert critic.report["successes"] == int(data.reward.sum()) and critic.report["steps"] == 300


def test_critic_targets_carry_over_from_the_previous_epoch():
    data = chain()
    first, _ = train_critic(data, data.act, SMALL, seed=5)
    fresh, _ = train_critic(data, data.act, RobotGateConfig(critic_hidden=(16,), critic_steps=0), seed=6)
    carried, _ = train_critic(data, data.act, RobotGateConfig(critic_hidden=(16,), critic_steps=0), seed=6,
                              previous=first)
    for w_fresh, w_carried, w_first in zip(fresh.weights, carried.weights, first.weights):
        assert (w_fresh[:2] == w_carried[:2]).all()  # the critics start fresh each epoch (the reference's new ac)
        assert (w_fresh[2:] == w_fresh[:2]).all()  # no previous critic: the targets are copies of them
        assert (w_carried[2:] == w_first[2:]).all()  # else the previous epoch's targets (the reference's ac_targ)


def test_critic_checkpoint_loads_without_code_and_refuses_anything_else(tmp_path):
    data = chain()
    critic, _ = train_critic(data, data.act, SMALL, seed=5)
    blob = critic.to_bytes()
    back = RiskCritic.from_bytes(blob)
    assert back.to_bytes() == blob and back.hidden == (16,)
    assert (back.safety(data.obs, data.act) == critic.safety(data.obs, data.act)).all()
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0xFF
    for bad in (blob[:100], bytes(flipped), b"not a checkpoint"):
        with pytest.raises(CheckpointError, match="c.npz"):
            RiskCritic.from_bytes(bad, source="c.npz")
    # an object array (what a pickle would carry) is refused, never unpickled
    buffer = io.BytesIO()
    np.savez(buffer, __header__=np.frombuffer(b'{"format": 1, "layers": 0}', np.uint8),
             mean=np.array([object()], dtype=object))
    with pytest.raises(CheckpointError, match="not a readable"):
        RiskCritic.from_bytes(buffer.getvalue())


# --------------------------------------------------------------------------
# the thresholds
# --------------------------------------------------------------------------


class StubCritic:
    """Q_R(o, a) = o[1] (the observation's second feature)."""

    def safety_one(self, obs: np.ndarray, act) -> float:
        return float(obs[1])


def drive(gate: ThriftyDAggerGate, episodes: list[list[tuple]]) -> tuple[list[Thresholds], list]:
    """Each episode a list of (doubt, Q_R, novice action, expert action) steps, driven through the gate as
    collect does (reset at each episode's start); returns the thresholds at each episode's start and after
    the last (one more reset), and the decisions of every step."""
    seen, decisions = [], []
    for steps in episodes:
        gate.reset(0)
        seen.append(gate.thresholds)
        for doubt, q, novice, expert in steps:
            gate.observe(np.array([0, q, 0, 0, 0, 0, 0], float), novice, doubt, expert)
            decisions.append(gate.decide(STATE, EMPTY))
    gate.reset(0)
    return [*seen, gate.thresholds], decisions


def records_of(episodes: list[list[tuple]], decisions: list, epoch: int = 1):
    """The Records collect would write for `drive`'s steps (doubt, safety, who drove, takeovers, rollouts)."""
    rows = [(k, step) for k, steps in enumerate(episodes) for step in steps]
    n = len(rows)
    return synthetic_records(
        n, doubt=np.array([s[0] for _, s in rows], np.float32), safety=np.array([d.safety for d in decisions], np.float32),
        expert_in_control=np.array([d.expert_in_control for d in decisions]), takeover=np.array([d.takeover for d in decisions]),
        labelled=np.array([d.labelled for d in decisions]), rollout=np.array([k for k, _ in rows], np.int32),
        epoch=np.full(n, epoch, np.int32))


AGREE, APART, EXPERT = (0.0, 4.5), (0.5, 4.5), (0.0, 4.5)


def test_novelty_and_risk_thresholds_are_refit_after_each_episode_by_the_reference_rule():
    config = RobotGateConfig(alpha=0.2, refit_after=4)
    start = Thresholds(novelty=1.0, risk_takeover=0.0, risk_handback=0.0, agreement=0.01)
    gate = ThriftyDAggerGate(start, StubCritic(), config)
    # every step familiar (doubt below every threshold), safe (Q_R above), so the novice drives throughout
    one = [(d, q, AGREE, EXPERT) for d, q in ((0.1, 0.9), (0.3, 0.7), (0.2, 0.8))]
    two = [(d, q, AGREE, EXPERT) for d, q in ((0.05, 0.95), (0.4, 0.6), (0.15, 0.85))]
    three = [(0.01, 0.99, AGREE, EXPERT)]
    seen, decisions = drive(gate, [one, two, three])
    assert not any(d.expert_in_control for d in decisions)
    assert seen[0] == start and seen[1] == start  # 3 estimates <= refit_after = 4: no refit yet
    # after episode two: n = 6, i = int(0.8 * 6) = 4
    doubts = np.float32([0.1, 0.3, 0.2, 0.05, 0.4, 0.15])
    qs = np.float32([0.9, 0.7, 0.8, 0.95, 0.6, 0.85])
    assert seen[2] == Thresholds(novelty=float(np.sort(doubts)[4]), risk_takeover=float(np.sort(qs)[::-1][4]),
                                 risk_handback=float(np.sort(qs)[3]), agreement=0.01)
    assert (seen[2].novelty, seen[2].risk_takeover, seen[2].risk_handback) == pytest.approx((0.3, 0.7, 0.85))
    # after episode three: n = 7, i = int(0.8 * 7) = 5; the median index int(0.5 * 7) = 3
    doubts, qs = np.append(doubts, np.float32(0.01)), np.append(qs, np.float32(0.99))
    assert (seen[3].novelty, seen[3].risk_takeover, seen[3].risk_handback) == pytest.approx(
        (np.sort(doubts)[5], np.sort(qs)[::-1][5], np.sort(qs)[3]))
    # the next epoch replays the same thresholds from the records (estimates restart each epoch)
    records = records_of([one, two, three], decisions)
    assert replay(start, [records], config) == seen[3]
    assert replay(start, [records, records], config) == refit(seen[3], records.doubt, records.safety, config)


def test_the_estimates_are_the_novice_mode_steps_takeovers_included():
    config = RobotGateConfig(alpha=0.5, refit_after=1)
    start = Thresholds(novelty=0.5, risk_takeover=0.2, risk_handback=0.3, agreement=0.01)
    gate = ThriftyDAggerGate(start, StubCritic(), config)
    steps = [(0.1, 0.9, AGREE, EXPERT), (0.8, 0.9, APART, EXPERT), (0.1, 0.9, APART, EXPERT), (0.1, 0.9, AGREE, EXPERT),
             (0.2, 0.6, AGREE, EXPERT)]
    seen, decisions = drive(gate, [steps])
    assert [d.expert_in_control for d in decisions] == [False, True, True, True, False]
    records = records_of([steps], decisions)
    assert novice_mode(records).tolist() == [True, True, False, False, True]  # the takeover step is one
    # n = 3 estimates (doubts 0.1, 0.8, 0.2): i = int(0.5 * 3) = 1
    assert seen[1].novelty == pytest.approx(0.2) and seen[1].risk_handback == pytest.approx(0.9)


def test_each_takeover_and_hand_back_case():
    config = RobotGateConfig()
    gate = ThriftyDAggerGate(Thresholds(novelty=0.5, risk_takeover=0.4, risk_handback=0.6, agreement=0.01),
                             StubCritic(), config)
    near, far = (0.05, 4.5), (0.2, 4.5)  # ||pi_N - pi_H||^2 = 0.0025 (< 0.01, agrees) and 0.04 (does not)
    seq = [  # (doubt, Q_R, novice action, expected: in control, labelled, takeover, cause)
        (0.4, 0.9, near, (False, False, False, 0)),  # familiar and safe: the novice drives
        (0.5, 0.4, far, (False, False, False, 0)),  # at both thresholds: neither novel (not >) nor risky (not <)
        (0.6, 0.9, far, (True, True, True, NOVELTY)),  # novel: takeover; the actions disagree: the expert keeps it
        (0.1, 0.9, far, (True, True, False, 0)),  # disagree (0.04 >= 0.01): the expert keeps control
        (0.1, 0.6, near, (True, True, False, 0)),  # agree but Q_R = 0.6 is not above 0.6: keeps control
        (0.9, 0.9, near, (True, True, False, 0)),  # agree and safe: hand back, novel or not (the reference
        # does not test novelty to hand back); this step is still the expert's, labelled
        (0.1, 0.3, near, (True, True, True, RISK)),  # familiar but risky (0.3 < 0.4): takeover on risk, and
        # the hand-back test at once: agree, but Q_R 0.3 <= 0.6: keeps control
        (0.1, 0.7, near, (True, True, False, 0)),  # hand back (the expert's step, labelled)
        (math.nan, 0.9, near, (True, True, True, NOVELTY)),  # a NaN doubt is novel; agree and safe: hand back
        # at once, the takeover step the expert's one labelled step
        (0.1, math.nan, near, (True, True, True, RISK)),  # a NaN estimate is risky, and never safe to hand back
        (0.1, 0.9, (math.nan, math.nan), (True, True, False, 0)),  # no novice action: no agreement
        (0.1, 0.9, near, (True, True, False, 0)),  # hand back
        (0.1, 0.9, near, (False, False, False, 0)),  # the novice drives
    ]
    for doubt, q, novice, expected in seq:
        gate.observe(np.array([0, q, 0, 0, 0, 0, 0], float), novice, doubt, EXPERT)
        d = gate.decide(STATE, EMPTY)
        assert (d.expert_in_control, d.labelled, d.takeover, d.cause) == expected, (doubt, q, novice)
        assert d.attending == d.expert_in_control
        assert d.safety == pytest.approx(q, nan_ok=True)


def test_decide_needs_observe_every_step():
    gate = ThriftyDAggerGate(Thresholds(0.5, 0.4, 0.6, 0.01), StubCritic(), RobotGateConfig())
    with pytest.raises(RuntimeError, match="observe"):
        gate.decide(STATE, EMPTY)


def test_first_thresholds_from_n1_on_held_out_demonstrations():
    from hgd.novice.split import held_out_rows

    data, novice = stub_seed_data()
    rows = np.sort(held_out_rows(50, 0.2, 3))
    train = np.setdiff1d(np.arange(50), rows)
    t = first_thresholds(novice, data, RobotGateConfig(alpha=0.1))
    assert t.novelty == pytest.approx(np.sort((rows + 1) / 50)[int(0.9 * 10)], abs=1e-7)
    assert t.agreement == pytest.approx(np.mean(np.where(train % 2 == 0, 0.1, 0.3) ** 2), abs=1e-7)  # mean ||da||^2
    assert (t.risk_takeover, t.risk_handback) == (0.48, 0.495)  # the reference's a priori values
    assert first_thresholds(novice, data, RobotGateConfig(agreement_tolerance=0.5)).agreement == 0.5


# --------------------------------------------------------------------------
# end to end
# --------------------------------------------------------------------------


def test_critic_epoch_and_the_epochs_gate_replay_what_the_rollout_did(tiny_world, tiny_setup, tiny_seed_data,
                                                                       tiny_novice, tiny_seed):
    from hgd.algorithms.methods import Need
    from hgd.protocol import MethodSetup, ProtocolConfig, RunConfig, make_gate, rollout_epoch
    from hgd.protocol.critic import critic_epoch

    robot = RobotGateConfig(critic_steps=30, critic_batch=64, novice_episodes=2, refit_after=5)
    made = critic_epoch(tiny_world, "thriftydagger", robot, tiny_novice, 1, tiny_seed, seed_data=tiny_seed_data)
    assert set(made.episodes.rollout.tolist()) == {0, 1} and not made.episodes.labelled.any()
    assert (made.episodes.doubt >= 0).all()
    for k in (0, 1):  # each an episode of at most success_horizon steps (the reference's test episodes)
        rows = made.episodes.select(made.episodes.rollout == k)
        assert len(rows) == robot.success_horizon or rows.terminated[-1] | rows.truncated[-1]
    again = critic_epoch(tiny_world, "thriftydagger", robot, tiny_novice, 1, tiny_seed, seed_data=tiny_seed_data)
    assert again.critic.to_bytes() == made.critic.to_bytes() and again.episodes.to_bytes() == made.episodes.to_bytes()
    setup = MethodSetup("thriftydagger", robot=robot)
    seed_inputs = {Need.FIRST_NOVICE: tiny_novice, Need.SEED_DATA: tiny_seed_data, Need.CRITIC: made.critic}
    gate = make_gate(tiny_world, tiny_setup, setup, 1, {**seed_inputs, Need.HISTORY: ()})
    start = gate.thresholds
    run = RunConfig(tiny_world, tiny_setup, ProtocolConfig(labels_per_epoch=60, max_steps_per_epoch=1500), tiny_seed)
    records = rollout_epoch(run, gate, tiny_novice, 1)
    gate.reset(0)  # the refit after the epoch's last episode
    assert replay(start, [records], robot) == gate.thresholds
    second = make_gate(tiny_world, tiny_setup, setup, 2, {**seed_inputs, Need.HISTORY: (records,)})
    assert second.thresholds == gate.thresholds
    # the labelled steps are exactly the expert's, the hand-back step included
    assert (records.labelled == records.expert_in_control).all()


# --------------------------------------------------------------------------
# issue 34: the reference's cadence (refits per 175-step segment) and critic schedule
# --------------------------------------------------------------------------


def test_thresholds_are_refit_after_every_175_step_segment_counted_across_roads():
    # a hand-built stream: one road of 600 steps, then one of 200; the doubt constant (never novel once
    # refit: novelty = the largest doubt), Q_R rising by 0.0005 a step (never risky: risk_takeover = the
    # smallest), so the novice drives throughout and only risk_handback, the median of Q_R, moves
    config = RobotGateConfig(alpha=0.001, refit_after=25)
    assert config.success_horizon == 175  # the reference's MAX_EP_LEN
    start = Thresholds(novelty=1.0, risk_takeover=0.0, risk_handback=0.0, agreement=0.01)
    gate = ThriftyDAggerGate(start, StubCritic(), config)
    roads = [[(0.1, 0.5 + 0.0005 * t, AGREE, EXPERT) for t in range(600)],
             [(0.1, 0.5 + 0.0005 * t, AGREE, EXPERT) for t in range(600, 800)]]
    used, decisions, refits = [], [], []
    for road in roads:
        gate.reset(0)
        for doubt, q, novice, expert in road:
            used.append(gate.thresholds)
            gate.observe(np.array([0, q, 0, 0, 0, 0, 0], float), novice, doubt, expert)
            decisions.append(gate.decide(STATE, EMPTY))
            refits.append(gate.refits)
    gate.reset(0)
    assert not any(d.expert_in_control for d in decisions)
    changed = [t for t in range(1, 800) if used[t] != used[t - 1]]
    # within road 1 at 175, 350, 525; its end (600, a shorter last segment) is refit at the next road's
    # start; road 2's segments count from its own start: 600 + 175 = 775; its end, 800, after the stream
    assert changed == [175, 350, 525, 600, 775]
    assert refits[174] == 1 and refits[349] == 2 and refits[524] == 3 and refits[599] == 3 and gate.refits == 6
    q = np.float32(0.5 + 0.0005 * np.arange(800))
    for t, n in ((175, 175), (350, 350), (525, 525), (600, 600), (775, 775)):  # the median of the n estimates
        assert used[t].risk_handback == float(np.sort(q[:n])[n // 2])
        assert used[t].novelty == pytest.approx(0.1) and used[t].risk_takeover == float(q[0])
    assert used[175].risk_handback == pytest.approx(0.5 + 0.0005 * 87)  # by hand: sorted(Q)[int(175 / 2)]
    records = records_of(roads, decisions)
    assert segment_ends(records, 175).tolist() == [175, 350, 525, 600, 775, 800]
    assert threshold_refits(records, config) == 6 == gate.refits
    assert replay(start, [records], config) == gate.thresholds  # the next epoch starts where this one ended
    # a segment with at most refit_after estimates so far is no refit (the reference's len(estimates) > 25)
    assert threshold_refits(records.select(np.arange(len(records)) < 20), config) == 0


def test_the_critic_trains_on_the_references_schedule():
    data = chain()
    tiny = RobotGateConfig(critic_hidden=(4,), critic_steps=3, critic_batch=10, critic_polyak=0.9)
    fresh, _ = train_critic(data, data.act, dataclasses.replace(tiny, critic_steps=0), seed=2)
    one, _ = train_critic(data, data.act, dataclasses.replace(tiny, critic_steps=1), seed=2)
    three, _ = train_critic(data, data.act, tiny, seed=2)
    # Polyak after steps 0 and 2 (every second step, from the first): 2 updates in 3 steps, 1 in 1
    assert (three.report["steps"], three.report["polyak_updates"]) == (3, 2)
    assert (one.report["steps"], one.report["polyak_updates"]) == (1, 1)
    assert RobotGateConfig().critic_steps // 2 == 6_250  # the reference's: 5 x 1,250 per iteration
    # after one step: target = 0.9 * the fresh critic (the first epoch's target copies it) + 0.1 * the stepped one
    for w0, w1 in zip(fresh.weights, one.weights):
        assert (w0[2:] == w0[:2]).all()
        assert w1[2:] == pytest.approx(0.9 * w0[:2] + 0.1 * w1[:2], abs=1e-7)
        assert not (w1[:2] == w0[:2]).all()  # the step moved the critics
    # each batch: min(#successes, int(10 * 0.1)) = 1 success, 9 other transitions, each part without repeats
    rng = np.random.default_rng(0)
    positives, negatives = np.flatnonzero(data.reward > 0), np.flatnonzero(data.reward == 0)
    rows = batches(rng, positives, negatives, 500, 50, 0.1)
    assert rows.shape == (500, 50) and (data.reward[rows[:, :5]] == 1).all() and (data.reward[rows[:, 5:]] == 0).all()
    assert all(len(set(r[5:])) == 45 and len(set(r[:5])) == 5 for r in rows.tolist())
    few = batches(rng, positives[:3], negatives, 4, 50, 0.1)  # 3 successes only: 3 of them, 47 others
    assert (data.reward[few] == 1).sum(axis=1).tolist() == [3, 3, 3, 3]


def test_the_numpy_critic_step_is_torchs():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    params = init_params((9, 8, 8, 1), 2, rng)
    grad, adam = params.like(), Adam(params.flat.size, 1e-3)
    x, y = rng.normal(size=(50, 9)).astype(np.float32), rng.random(50).astype(np.float32)
    theirs = [torch.tensor(v.copy(), requires_grad=True) for v in params.views]
    optimiser = torch.optim.Adam(theirs, lr=1e-3)
    for _ in range(3):
        loss = loss_and_gradient(params, grad, x, y)
        h = torch.from_numpy(x).expand(2, -1, -1)
        for i in range(3):
            h = torch.baddbmm(theirs[2 * i + 1], h, theirs[2 * i])
            h = torch.tanh(h) if i < 2 else h
        their_loss = (torch.sigmoid(h[..., 0]) - torch.from_numpy(y)).square().mean(dim=1).sum()
        optimiser.zero_grad()
        their_loss.backward()
        assert loss == pytest.approx(float(their_loss.detach()), rel=1e-6)
        for mine, t in zip(grad.views, theirs):
            assert mine == pytest.approx(t.grad.numpy(), abs=1e-7)
        optimiser.step()
        adam.step(params.flat, grad.flat)
        for mine, t in zip(params.views, theirs):
            assert mine == pytest.approx(t.detach().numpy(), abs=1e-6)


def test_the_critic_stage_refuses_a_method_without_a_critic_naming_those_with_one(monkeypatch):
    from pipeline import critic

    with pytest.raises(ConfigError, match=r"method 'dagger' learns no risk critic \(only thriftydagger does\)"):
        critic.run(None, "dagger", 1)  # refused before the stage reads anything
    # the learners come from the registry: a second method with a critic is named too
    real = critic.get_method
    learner = lambda name: dataclasses.replace(real("ensembledagger"), needs=real("thriftydagger").needs)  # noqa: E731
    monkeypatch.setattr(critic, "get_method", lambda name: learner(name) if name == "ensembledagger" else real(name))
    with pytest.raises(ConfigError, match=r"\(only ensembledagger, thriftydagger do\)"):
        critic.run(None, "bc", 1)
