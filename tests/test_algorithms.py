"""Tests of hgd.algorithms: beta schedules, gates, the shared rollout loop, records and tau.

Expectations are hand-computed where possible (beta values, tau on small logs, the
human gate's hand-back step count with dt = 0.1 s and min_hold = 1 s).
"""

from __future__ import annotations

import dataclasses

import io
import json
import math

import numpy as np
import pytest
from conftest import synthetic_records

from hgd.algorithms import (
    COLUMNS,
    SCHEMA_VERSION,
    CoinFlipGate,
    ConstantSchedule,
    Decision,
    ExpertOnlyGate,
    ExponentialSchedule,
    HumanGatedGate,
    LinearSchedule,
    Records,
    collect,
    derive_seed,
    fit_threshold,
    make_schedule,
)
from hgd.algorithms.gates import cause_bit
from hgd.errors import ConfigError, DataError
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ScriptedExpert
from hgd.novice.ensemble import Ensemble
from hgd.npz import pack
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

WORLD = WorldConfig(road_length=300)


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------


class HardLeftNovice:
    """A deliberately bad novice: always steers hard left, beyond the world's steering
    limit (so the env has to clip it); its doubt is the lateral offset y = obs[0]."""

    STEER, SPEED = 0.7, 4.5

    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        return np.array([self.STEER, self.SPEED]), float(obs[0])

    def doubt(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64)[..., 0]


def make_expert() -> SimulatedHuman:
    return SimulatedHuman(ScriptedExpert(WORLD), HumanConfig(), WORLD.dt)


def assert_records_equal(a: Records, b: Records) -> None:
    assert len(a) == len(b)
    for name in COLUMNS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def repack(data: bytes, header_update: dict | None = None, **arrays: np.ndarray) -> bytes:
    """Re-save a records file with a modified header and/or columns (checksums untouched)."""
    with np.load(io.BytesIO(data)) as npz:
        contents = {name: npz[name] for name in npz.files}
    header = json.loads(bytes(contents.pop("__header__")).decode())
    header.update(header_update or {})
    contents.update(arrays)
    buffer = io.BytesIO()
    np.savez(buffer, __header__=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8), **contents)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def bc_records(tiny_seed_data: Records, tiny_world: WorldConfig) -> Records:
    """conftest's D_BC: 300 labels of expert-only driving (collect with ExpertOnlyGate, epoch 0)."""
    assert tiny_world == WORLD  # the world this module's helpers clip and gate with
    return tiny_seed_data


# --------------------------------------------------------------------------
# beta schedules
# --------------------------------------------------------------------------


def test_exponential_schedule_is_the_papers_085_times_085_per_epoch():
    beta = ExponentialSchedule()
    # 0.85, 0.85^2, 0.85^3
    assert beta(1) == pytest.approx(0.85, abs=1e-12)
    assert beta(2) == pytest.approx(0.7225, abs=1e-12)
    assert beta(3) == pytest.approx(0.614125, abs=1e-12)
    assert make_schedule("exponential")(3) == pytest.approx(0.614125, abs=1e-12)
    assert ExponentialSchedule(initial=0.5, decay=0.5)(3) == pytest.approx(0.125, abs=1e-12)


def test_linear_schedule_endpoints_midpoint_and_clamping():
    beta = LinearSchedule(initial=0.85, final=0.15, epochs=5)
    assert beta(1) == pytest.approx(0.85, abs=1e-12)
    assert beta(3) == pytest.approx(0.5, abs=1e-12)  # half way: (0.85 + 0.15) / 2
    assert beta(5) == pytest.approx(0.15, abs=1e-12)
    assert beta(2) == pytest.approx(0.675, abs=1e-12)  # 0.85 - 0.7 / 4
    assert beta(9) == pytest.approx(0.15, abs=1e-12)  # stays at final after the last epoch
    assert LinearSchedule(initial=0.6, final=0.1, epochs=1)(4) == 0.6
    assert make_schedule("linear", initial=1.0, final=0.0, epochs=3)(2) == pytest.approx(0.5)


def test_constant_schedule():
    beta = ConstantSchedule(0.3)
    assert [beta(i) for i in (1, 2, 10)] == [0.3, 0.3, 0.3]
    assert make_schedule("constant", beta=0.25)(7) == 0.25


def test_schedule_rejects_values_outside_unit_interval_naming_the_field():
    with pytest.raises(ConfigError, match=r"schedule\.initial"):
        make_schedule("exponential", initial=1.2)
    with pytest.raises(ConfigError, match=r"schedule\.decay"):
        ExponentialSchedule(decay=-0.1)
    with pytest.raises(ConfigError, match=r"schedule\.final"):
        LinearSchedule(final=float("nan"))
    with pytest.raises(ConfigError, match=r"schedule\.epochs"):
        LinearSchedule(epochs=0)
    with pytest.raises(ConfigError, match=r"schedule\.beta"):
        ConstantSchedule(2.0)


def test_unknown_schedule_kind_and_parameter():
    with pytest.raises(ConfigError, match=r"schedule\.kind 'cosine'.*exponential"):
        make_schedule("cosine")
    with pytest.raises(ConfigError, match="'linear'"):
        make_schedule("linear", decay=0.5)


# --------------------------------------------------------------------------
# gates
# --------------------------------------------------------------------------


EMPTY = Layout([], WORLD)


def test_expert_only_gate_always_expert_labelled_no_takeover():
    gate = ExpertOnlyGate()
    assert not gate.needs_novice
    gate.reset(0)
    for state in [(5.0, 1.5, 0.0, 4.5), (50.0, 4.0, 1.0, 0.0)]:  # safe and wildly unsafe
        assert gate.decide(state, EMPTY) == Decision(expert_in_control=True, labelled=True, takeover=False, attending=True)


def test_coin_flip_gate_fraction_matches_beta_and_every_step_is_labelled():
    gate = CoinFlipGate(0.3)
    assert gate.needs_novice
    gate.reset(123)
    decisions = [gate.decide((0.0, 0.0, 0.0, 0.0), EMPTY) for _ in range(10_000)]
    share = np.mean([d.expert_in_control for d in decisions])
    assert abs(share - 0.3) < 0.02  # sd = sqrt(0.3 * 0.7 / 1e4) = 0.0046: > 4 sd
    assert all(d.labelled and d.attending for d in decisions)
    # a takeover (cause coin) is a step the coin gives the expert after one of the novice's, or the first
    control = [d.expert_in_control for d in decisions]
    assert [d.takeover for d in decisions] == [c and not p for c, p in zip(control, [False, *control[:-1]])]
    assert {d.cause for d in decisions if d.takeover} == {cause_bit("coin")}
    assert {d.cause for d in decisions if not d.takeover} == {0}


def test_coin_flip_gate_is_reproducible_by_seed():
    def sequence(seed: int) -> list[bool]:
        gate = CoinFlipGate(0.5)
        gate.reset(seed)
        return [gate.decide((0.0, 0.0, 0.0, 0.0), EMPTY).expert_in_control for _ in range(500)]

    assert sequence(7) == sequence(7)
    assert sequence(7) != sequence(8)


def test_coin_flip_gate_extremes_and_invalid_beta():
    for beta, expected in ((0.0, False), (1.0, True)):
        gate = CoinFlipGate(beta)
        gate.reset(1)
        assert {gate.decide((0.0, 0.0, 0.0, 0.0), EMPTY).expert_in_control for _ in range(200)} == {expected}
    for beta in (-0.01, 1.01):
        with pytest.raises(ConfigError, match="beta"):
            CoinFlipGate(beta)


def test_human_gated_gate_labels_expert_control_and_flags_only_first_step():
    # default GateConfig, unfitted: max_heading 0.40 (UNFITTED), return_heading 0.1, min_hold 1 s = 10 steps
    gate = HumanGatedGate(WORLD)
    assert GateConfig().max_heading is None and gate.human_gate.config.max_heading == 0.40
    assert (GateConfig().return_heading, GateConfig().min_hold) == (0.1, 1.0)
    assert gate.needs_novice
    gate.reset(0)
    lane = WORLD.lane_center(0)
    safe = (20.0, lane, 0.0, 4.5)  # on the lane centre, aligned: inside the strict return set too
    unsafe = (20.0, lane, 0.5, 4.5)  # heading 0.5 rad > 0.40
    loose = (20.0, lane, 0.2, 4.5)  # permitted (0.2 < 0.40) but not strict (> 0.1): no hand-back
    states = [safe, safe, unsafe] + [safe] * 9 + [safe, safe] + [unsafe, unsafe] + [loose] * 9 + [loose, safe, safe]
    control = [False, False, True] + [True] * 9 + [False, False] + [True, True] + [True] * 9 + [True, False, False]
    takeover = [False, False, True] + [False] * 9 + [False, False] + [True, False] + [False] * 9 + [False] * 3
    decisions = [gate.decide(s, EMPTY) for s in states]
    assert [d.expert_in_control for d in decisions] == control
    assert [d.labelled for d in decisions] == control
    assert [d.attending for d in decisions] == control
    assert [d.takeover for d in decisions] == takeover
    # reset drops control
    gate.decide(unsafe, EMPTY)
    gate.reset(1)
    assert gate.decide(safe, EMPTY) == Decision(False, False, False, False)


def test_human_gated_gate_uses_its_gate_config():
    state = (20.0, WORLD.lane_center(1), 0.5, 4.5)  # heading 0.5 rad, drifting left but far from the edge
    lenient = HumanGatedGate(WORLD, GateConfig(max_heading=0.6, return_heading=0.1))
    lenient.reset(0)
    assert not lenient.decide(state, EMPTY).expert_in_control
    default = HumanGatedGate(WORLD)
    default.reset(0)
    assert default.decide(state, EMPTY).takeover


# --------------------------------------------------------------------------
# the rollout loop
# --------------------------------------------------------------------------


def clip_actions(actions: np.ndarray) -> np.ndarray:
    lo = np.array([-WORLD.max_steering, 0.0], np.float32)
    hi = np.array([WORLD.max_steering, WORLD.max_speed], np.float32)
    return np.clip(actions, lo, hi)


def test_collect_bc_rows(bc_records: Records, tiny_seed: int):
    r = bc_records
    assert len(r) == 300 and r.n_labels == 300
    assert r.labelled.all() and r.expert_in_control.all() and not r.takeover.any()
    assert np.isnan(r.novice_action).all() and np.isnan(r.doubt).all()
    assert np.array_equal(r.executed_action, clip_actions(r.expert_action))
    assert (r.epoch == 0).all() and (r.rollout == 0).all()
    assert r.seed[0] == derive_seed(tiny_seed, 0, 0)  # road j of epoch e is derive_seed(seed, e, j)
    assert np.isfinite(r.obs).all() and np.isfinite(r.state).all()
    assert (r.distance > 0).all()
    # state x_t is recorded before the step: the next row's state is where the step took the car,
    # and `distance` is the path length of that step
    assert r.state[0, 0] == WORLD.ego_start_x
    step = np.hypot(np.diff(r.state[:, 0]), np.diff(r.state[:, 1]))
    np.testing.assert_allclose(step, r.distance[:-1], rtol=1e-3)


def test_collect_dagger_executes_the_coin_flips_choice(make_sim):
    r = collect(make_sim(WORLD), make_expert(), CoinFlipGate(0.5), HardLeftNovice(), labels=400, max_steps=10**6, seed=4, epoch=2)
    assert len(r) == 400 and r.labelled.all()
    expert = r.expert_in_control
    first = np.concatenate(([True], np.diff(r.rollout) != 0))
    assert (r.takeover == (expert & ~(np.concatenate(([False], expert[:-1])) & ~first))).all()  # the coin's takeovers
    assert 0.4 < expert.mean() < 0.6  # sd 0.025
    assert np.array_equal(r.executed_action[expert], clip_actions(r.expert_action[expert]))
    # the novice's 0.7 rad steering is clipped to the world's 0.5 rad
    assert np.array_equal(r.novice_action, np.tile(np.float32([0.7, 4.5]), (400, 1)))
    assert np.array_equal(r.executed_action[~expert], np.tile(np.float32([0.5, 4.5]), ((~expert).sum(), 1)))
    # the doubt is recorded at every step, from the observation the novice saw
    assert np.array_equal(r.doubt, r.obs[:, 0])
    assert (r.epoch == 2).all()


def check_hgdagger_records(r: Records) -> None:
    assert np.array_equal(r.labelled, r.expert_in_control)
    assert r.takeover.sum() > 0, "the test needs takeovers"
    assert (r.expert_in_control[r.takeover]).all()
    # a takeover is exactly the first step of each stretch of expert control (within a rollout)
    previous = np.concatenate([[False], r.expert_in_control[:-1]])
    new_rollout = np.concatenate([[True], np.diff(r.rollout) != 0])
    first_of_stretch = r.expert_in_control & (~previous | new_rollout)
    assert np.array_equal(r.takeover, first_of_stretch)
    assert np.isfinite(r.doubt).all() and np.isfinite(r.novice_action).all()
    assert np.array_equal(r.executed_action[r.expert_in_control], clip_actions(r.expert_action[r.expert_in_control]))
    novice_rows = ~r.expert_in_control
    assert novice_rows.any()
    assert np.array_equal(r.executed_action[novice_rows], clip_actions(r.novice_action[novice_rows]))
    # the intervention log I is the doubt at takeover rows, in order
    assert np.array_equal(r.interventions(), r.doubt[r.takeover])


def test_collect_hgdagger_with_a_bad_novice(make_sim):
    novice = HardLeftNovice()
    r = collect(make_sim(WORLD), make_expert(), HumanGatedGate(WORLD), novice, labels=300, max_steps=10**6, seed=5, epoch=1)
    check_hgdagger_records(r)
    assert r.n_labels == 300 and r.takeover.sum() >= 5
    log = r.interventions()
    assert log.dtype == np.float32 and log.shape == (r.takeover.sum(),)
    # the doubt recomputed on the takeover observations is the logged doubt (here: y)
    np.testing.assert_array_equal(log, novice.doubt(r.obs[r.takeover]).astype(np.float32))
    np.testing.assert_allclose(log, r.state[r.takeover, 1], atol=1e-6)


def test_collect_hgdagger_with_a_trained_ensemble(make_sim, tiny_novice: Ensemble):
    r = collect(make_sim(WORLD), make_expert(), HumanGatedGate(WORLD), tiny_novice, labels=150, max_steps=5000, seed=6, epoch=1)
    check_hgdagger_records(r)
    takeover_obs = r.obs[r.takeover]
    np.testing.assert_allclose(r.interventions(), tiny_novice.doubt(takeover_obs), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(r.novice_action, tiny_novice.act(r.obs), rtol=1e-5, atol=1e-6)


def test_collect_label_budget_is_exact(make_sim):
    for gate, novice in ((ExpertOnlyGate(), None), (HumanGatedGate(WORLD), HardLeftNovice()), (CoinFlipGate(0.2), HardLeftNovice())):
        r = collect(make_sim(WORLD), make_expert(), gate, novice, labels=137, max_steps=10**6, seed=8, epoch=1)
        assert r.n_labels == 137, type(gate).__name__
        assert r.labelled[-1]  # stops on the step that gave the last label


def test_collect_spans_several_roads_until_the_budget_is_met(make_sim):
    # a 300 m road takes about 300 / 4.5 / 0.1 = 660 steps: 1500 labels need three roads
    r = collect(make_sim(WORLD), make_expert(), ExpertOnlyGate(), None, labels=1500, max_steps=10**6, seed=9, epoch=1)
    assert r.n_labels == 1500
    assert list(np.unique(r.rollout)) == [0, 1, 2]
    for j in range(3):
        assert set(r.seed[r.rollout == j]) == {derive_seed(9, 1, j)}


def test_collect_step_bound_stops_early_and_reports_labels_gathered(make_sim):
    calls: list[tuple[int, int]] = []
    r = collect(make_sim(WORLD), make_expert(), HumanGatedGate(WORLD), HardLeftNovice(), labels=10**6, max_steps=250,
                seed=10, epoch=1, progress=lambda labels, steps: calls.append((labels, steps)))
    assert len(r) == 250
    assert 0 < r.n_labels < 250
    assert r.n_labels == int(r.labelled.sum()) == int(r.expert_in_control.sum())
    assert calls[0] == (int(r.labelled[:200].sum()), 200)  # every 200 steps
    assert calls[-1] == (r.n_labels, 250)  # and at the end

    bc = collect(make_sim(WORLD), make_expert(), ExpertOnlyGate(), None, labels=137, max_steps=50, seed=10, epoch=1)
    assert len(bc) == 50 and bc.n_labels == 50


def test_collect_zero_budget_and_bad_arguments(make_sim):
    assert len(collect(make_sim(WORLD), make_expert(), ExpertOnlyGate(), None, labels=0, max_steps=100, seed=0, epoch=0)) == 0
    assert len(collect(make_sim(WORLD), make_expert(), ExpertOnlyGate(), None, labels=10, max_steps=0, seed=0, epoch=0)) == 0
    with pytest.raises(ConfigError, match="labels"):
        collect(make_sim(WORLD), make_expert(), ExpertOnlyGate(), None, labels=-1, max_steps=100, seed=0, epoch=0)
    with pytest.raises(ConfigError, match="novice is required"):
        collect(make_sim(WORLD), make_expert(), HumanGatedGate(WORLD), None, labels=10, max_steps=100, seed=0, epoch=1)


def test_collect_is_deterministic_by_seed(make_sim):
    def run(seed: int) -> Records:
        return collect(make_sim(WORLD), make_expert(), CoinFlipGate(0.6), HardLeftNovice(), labels=300, max_steps=10**6,
                       seed=seed, epoch=1)

    a, b, c = run(11), run(11), run(12)
    assert_records_equal(a, b)
    assert not np.array_equal(a.state, c.state)
    assert not np.array_equal(a.expert_in_control, c.expert_in_control)
    assert a.seed[0] != c.seed[0]


def test_every_method_sees_the_same_roads_in_an_epoch(make_sim):
    kw = dict(labels=50, max_steps=10**6, seed=13, epoch=2)
    bc = collect(make_sim(WORLD), make_expert(), ExpertOnlyGate(), None, **kw)
    hg = collect(make_sim(WORLD), make_expert(), HumanGatedGate(WORLD), HardLeftNovice(), **kw)
    assert bc.seed[0] == hg.seed[0] == derive_seed(13, 2, 0)
    # the first observation (start lane, obstacles ahead) is the same road's
    assert np.array_equal(bc.obs[0], hg.obs[0])


def test_derive_seed_is_stable_and_63_bit():
    s = derive_seed(1, 2, 3)
    assert s == derive_seed(1, 2, 3) and 0 <= s < 2**63
    assert len({derive_seed(0, e, j) for e in range(5) for j in range(5)}) == 25


# --------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------


def test_records_round_trip(make_sim, bc_records: Records):
    assert_records_equal(Records.from_bytes(bc_records.to_bytes()), bc_records)
    hg = collect(make_sim(WORLD), make_expert(), HumanGatedGate(WORLD), HardLeftNovice(), labels=50, max_steps=10**6, seed=14, epoch=3)
    back = Records.from_bytes(hg.to_bytes())
    assert_records_equal(back, hg)
    assert np.array_equal(back.interventions(), hg.interventions())
    assert_records_equal(Records.from_bytes(Records.empty().to_bytes()), Records.empty())


def test_records_truncated_file_is_refused(bc_records: Records):
    data = bc_records.to_bytes()
    for keep in (0, 10, len(data) // 2, len(data) - 1):
        with pytest.raises(DataError, match=r"run\.npz: not a readable hgd records file"):
            Records.from_bytes(data[:keep], source="run.npz")


def test_records_flipped_byte_is_refused(bc_records: Records):
    data = bc_records.to_bytes()
    for position in (len(data) // 2, *np.linspace(200, len(data) - 200, 15).astype(int)):
        corrupt = bytearray(data)
        corrupt[position] ^= 0xFF
        with pytest.raises(DataError, match=r"run\.npz: (not a readable|.*checksum)"):
            Records.from_bytes(bytes(corrupt), source="run.npz")


def test_records_checksum_names_the_column(bc_records: Records):
    distance = bc_records.distance.copy()
    distance[5] += 1.0
    data = repack(bc_records.to_bytes(), distance=distance)  # a valid zip, but not what was written
    with pytest.raises(DataError, match=r"column 'distance' fails its checksum"):
        Records.from_bytes(data)


@pytest.mark.parametrize("column", ["obs", "expert_action"])
def test_a_forged_records_file_with_a_non_finite_label_is_refused_naming_the_file(bc_records: Records, column):
    """A forger who rewrites the checksums too still gets refused, on reading, by the file's name."""
    values = getattr(bc_records, column).copy()
    row = int(np.flatnonzero(bc_records.labelled)[7])
    values[row, 0] = np.inf
    forged = dataclasses.replace(bc_records, **{column: values}).to_bytes()  # valid checksums
    with pytest.raises(DataError, match=rf"^seed_2\.npz: dataset column '{column}' has non-finite values "
                                        r"\(first at labelled row 7\)$"):
        Records.from_bytes(forged, source="seed_2.npz")


def _forged(records: Records, **columns: np.ndarray) -> bytes:
    """records' file with `columns` replaced, its checksums rewritten to match (a forger's file)."""
    arrays = {name: np.ascontiguousarray(columns.get(name, getattr(records, name))) for name in COLUMNS}
    return pack({"schema_version": SCHEMA_VERSION, "rows": len(records)}, arrays)


def test_a_records_column_of_another_type_is_refused_not_cast(bc_records: Records):
    data = _forged(bc_records, labelled=bc_records.labelled.astype(np.int8))
    with pytest.raises(DataError, match=r"^seed_2\.npz: records column type\(s\): labelled is int8, not bool$"):
        Records.from_bytes(data, source="seed_2.npz")


def test_a_records_column_of_another_shape_or_length_is_refused_naming_the_file(bc_records: Records):
    with pytest.raises(DataError, match=r"^seed_2\.npz: records column 'obs' must have shape \(T, 7\)"):
        Records.from_bytes(_forged(bc_records, obs=bc_records.obs[:, :6]), source="seed_2.npz")
    with pytest.raises(DataError, match=r"^seed_2\.npz: records column 'doubt' has \d+ rows, expected \d+ like 'obs'$"):
        Records.from_bytes(_forged(bc_records, doubt=bc_records.doubt[:-1]), source="seed_2.npz")


def test_records_wrong_schema_version_is_refused(bc_records: Records):
    data = repack(bc_records.to_bytes(), {"schema_version": SCHEMA_VERSION + 1})
    with pytest.raises(DataError, match=rf"d\.npz: records schema version {SCHEMA_VERSION + 1}, this hgd reads {SCHEMA_VERSION}"):
        Records.from_bytes(data, source="d.npz")


def test_records_missing_column_is_named(bc_records: Records):
    with np.load(io.BytesIO(bc_records.to_bytes())) as npz:
        contents = {name: npz[name] for name in npz.files if name != "takeover"}
    buffer = io.BytesIO()
    np.savez(buffer, **contents)
    with pytest.raises(DataError, match="lack column.*takeover"):
        Records.from_bytes(buffer.getvalue())


def test_records_mismatched_lengths_and_shapes_name_the_column():
    with pytest.raises(DataError, match=r"'labelled' has 4 rows, expected 5"):
        synthetic_records(5, labelled=np.ones(4, bool))
    with pytest.raises(DataError, match=r"'obs' must have shape \(T, 7\)"):
        synthetic_records(5, obs=np.zeros((5, 6), np.float32))
    with pytest.raises(DataError, match=r"'seed' must have shape \(T,\)"):
        synthetic_records(5, seed=np.zeros((5, 1), np.int64))


def test_training_arrays_names_the_non_finite_column_and_row():
    labelled = np.array([True, False, True, True, True])
    obs = np.zeros((5, 7), np.float32)
    obs[3, 2] = np.nan  # row 3 is the labelled row at index 2 (rows 0, 2, 3, 4 are labelled)
    with pytest.raises(DataError, match=r"'obs' has non-finite values \(first at labelled row 2\)"):
        synthetic_records(5, labelled=labelled, obs=obs).training_arrays()
    actions = np.zeros((5, 2), np.float32)
    actions[4, 0] = np.inf
    with pytest.raises(DataError, match=r"'expert_action' has non-finite values \(first at labelled row 3\)"):
        synthetic_records(5, labelled=labelled, expert_action=actions).training_arrays()
    # a NaN in an unlabelled row is not training data
    obs = np.zeros((5, 7), np.float32)
    obs[1] = np.nan
    x, y = synthetic_records(5, labelled=labelled, obs=obs).training_arrays()
    assert x.shape == (4, 7) and y.shape == (4, 2) and np.isfinite(x).all()


def test_training_arrays_of_an_empty_dataset():
    with pytest.raises(DataError, match="no labelled rows"):
        Records.empty().training_arrays()
    with pytest.raises(DataError, match="no labelled rows"):
        synthetic_records(3, labelled=np.zeros(3, bool)).training_arrays()


def test_records_select_concatenate_and_summary():
    a = synthetic_records(3, distance=np.float32([1, 2, 3]), takeover=np.array([False, True, False]),
                          expert_in_control=np.array([False, True, True]))
    b = synthetic_records(2, distance=np.float32([4, 5]), labelled=np.array([False, True]), epoch=np.int32([1, 1]))
    both = Records.concatenate([a, b])
    assert list(both.distance) == [1, 2, 3, 4, 5]
    assert list(both.labelled_only().distance) == [1, 2, 3, 5]
    assert len(Records.concatenate([])) == 0
    s = both.summary()
    assert s["rows"] == 5 and s["labels"] == 4 and s["takeovers"] == 1 and s["rollouts"] == 2
    assert s["expert_share"] == pytest.approx(2 / 5) and s["metres"] == pytest.approx(15.0)


# --------------------------------------------------------------------------
# tau
# --------------------------------------------------------------------------


def test_tau_is_the_mean_of_the_final_quarter():
    fit = fit_threshold(np.arange(1, 9))  # floor(0.75 * 8) = 6: entries 6, 7 (zero-based) = 7, 8
    assert fit.tau == 7.5 and fit.interventions == 8 and fit.used == 2 and fit.note is None

    fit = fit_threshold([10.0, 20.0, 30.0, 40.0, 50.0])  # floor(3.75) = 3: mean(40, 50)
    assert fit.tau == 45.0 and fit.used == 2 and fit.note is None

    fit = fit_threshold([1.0, 2.0, 3.0, 9.0])  # floor(3) = 3: only the last entry
    assert fit.tau == 9.0 and fit.used == 1

    fit = fit_threshold(np.arange(12.0))  # floor(9) = 9: mean(9, 10, 11)
    assert fit.tau == 10.0 and fit.used == 3

    # order matters: the final quarter is the most recent interventions
    assert fit_threshold([8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0]).tau == 1.5


def test_tau_with_fewer_than_four_entries_keeps_eq_4_and_warns():
    fit = fit_threshold([1.0, 2.0, 6.0])  # floor(0.75 * 3) = 2: I[2:] = [6]
    assert fit.tau == 6.0 and fit.interventions == 3 and fit.used == 1
    assert fit.note is not None and "3 intervention" in fit.note
    assert fit_threshold([0.1, 0.9]).tau == 0.9  # floor(1.5) = 1
    assert fit_threshold([0.25]).tau == 0.25


def test_tau_refuses_empty_and_non_finite_logs():
    with pytest.raises(DataError, match="empty"):
        fit_threshold(np.array([]))
    with pytest.raises(DataError, match="non-finite doubt at entry 2"):
        fit_threshold([1.0, 2.0, math.nan, 4.0])
    with pytest.raises(DataError, match="fraction"):
        fit_threshold([1.0, 2.0, 3.0, 4.0], fraction=0.0)
