"""Tests of hgd.protocol: the paper's Algorithm 1 on a tiny protocol, and its input checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hgd.algorithms import COLUMNS, LinearSchedule, Records, ThresholdFit, derive_seed, fit_threshold
from hgd.errors import ConfigError, DataError
from hgd.experts.human import HUMAN_PRESETS
from hgd.novice.ensemble import Ensemble, EnsembleConfig
from hgd.protocol import (
    ExpertSetup,
    MethodRun,
    MethodSetup,
    ProtocolConfig,
    aggregate,
    collect_seed_data,
    interventions_per_metre,
    rollout_epoch,
    run_method,
    train_novice,
    training_seed,
)
from hgd.world.config import WorldConfig

WORLD = WorldConfig(road_length=300)
SETUP = ExpertSetup()
PROTOCOL = ProtocolConfig(seed_labels=300, epochs=2, labels_per_epoch=100, max_steps_per_epoch=3000)
ENSEMBLE = EnsembleConfig(members=3, hidden=(16,), max_epochs=5)
SEED = 21
# dagger's beta: 0.9 in epoch 1, 0.1 in epoch 2 (far apart, so 100 coin flips each tell them apart)
DAGGER = MethodSetup("dagger", LinearSchedule(initial=0.9, final=0.1, epochs=2))


def synthetic_records(n: int, **columns: np.ndarray) -> Records:
    values = {name: np.zeros((n, *shape), dtype) for name, (dtype, shape) in COLUMNS.items()}
    values["labelled"] = np.ones(n, bool)
    values.update(columns)
    return Records(**values)


@pytest.fixture(scope="module")
def seed_data() -> Records:
    return collect_seed_data(WORLD, SETUP, PROTOCOL.seed_labels, SEED, max_steps=PROTOCOL.max_seed_steps)


@pytest.fixture(scope="module")
def first_novice(seed_data: Records) -> Ensemble:
    novice, _ = train_novice(seed_data, dataclasses.replace(ENSEMBLE, seed=training_seed(SEED, None, 0)))
    return novice


@pytest.fixture(scope="module")
def runs(seed_data: Records, first_novice: Ensemble) -> dict[str, MethodRun]:
    methods = {"bc": MethodSetup("bc"), "dagger": DAGGER, "hgdagger": MethodSetup("hgdagger")}
    return {name: run_method(WORLD, SETUP, m, PROTOCOL, ENSEMBLE, seed_data, first_novice, SEED) for name, m in methods.items()}


# --------------------------------------------------------------------------
# the tiny protocol end to end
# --------------------------------------------------------------------------


def test_seed_data_is_expert_only_epoch_zero(seed_data: Records):
    assert len(seed_data) == seed_data.n_labels == 300
    assert seed_data.expert_in_control.all() and not seed_data.takeover.any()
    assert (seed_data.epoch == 0).all()
    assert seed_data.seed[0] == derive_seed(SEED, 0, 0)


def test_bc_and_dagger_grow_the_dataset_by_labels_per_epoch(runs: dict[str, MethodRun], first_novice: Ensemble):
    expected = [PROTOCOL.seed_labels + epoch * PROTOCOL.labels_per_epoch for epoch in range(PROTOCOL.epochs + 1)]
    assert expected == [300, 400, 500]
    for name in ("bc", "dagger"):
        run = runs[name]
        assert run.method == name
        assert run.label_counts == expected, name
        assert len(run.novices) == PROTOCOL.epochs + 1 and run.novices[0] is first_novice
        assert all(isinstance(n, Ensemble) for n in run.novices)
        assert len(run.rollouts) == PROTOCOL.epochs
        for epoch, records in enumerate(run.rollouts, start=1):
            assert len(records) == records.n_labels == PROTOCOL.labels_per_epoch  # every step is a label
            assert (records.epoch == epoch).all()
        assert run.threshold is None
        assert run.timings["rollout_s"] > 0 and run.timings["train_s"] > 0
    assert runs["bc"].rollouts[0].expert_in_control.all()


def test_dagger_expert_share_falls_with_beta(runs: dict[str, MethodRun]):
    shares = [r.expert_in_control.mean() for r in runs["dagger"].rollouts]
    assert shares[0] > shares[1]
    for share, beta in zip(shares, (0.9, 0.1)):
        assert abs(share - beta) < 0.13  # 100 flips: sd <= 0.03
    # the novice drives the non-expert steps: its actions are recorded on every row
    assert np.isfinite(runs["dagger"].rollouts[1].novice_action).all()


def test_hgdagger_dataset_is_the_labelled_rows_gathered(runs: dict[str, MethodRun], seed_data: Records):
    run = runs["hgdagger"]
    bc_counts = runs["bc"].label_counts
    gathered = np.cumsum([0] + [r.n_labels for r in run.rollouts])
    assert run.label_counts == [seed_data.n_labels + int(g) for g in gathered]
    assert all(h <= b for h, b in zip(run.label_counts, bc_counts))
    for records in run.rollouts:
        assert np.array_equal(records.labelled, records.expert_in_control)
        # each epoch ends on the label budget or on the step bound
        assert records.n_labels == PROTOCOL.labels_per_epoch or len(records) == PROTOCOL.max_steps_per_epoch


def test_hgdagger_learns_tau_from_its_interventions(runs: dict[str, MethodRun]):
    run = runs["hgdagger"]
    log = Records.concatenate(run.rollouts).interventions()
    assert log.size > 0, "the tiny protocol should see takeovers"
    assert isinstance(run.threshold, ThresholdFit)
    assert run.threshold.interventions == log.size == sum(int(r.takeover.sum()) for r in run.rollouts)
    assert run.threshold == fit_threshold(log)
    assert run.threshold.tau > 0  # doubts are non-negative ensemble spreads
    # the logged doubt is N_i's doubt at the takeover observation, N_i being the novice that drove epoch i
    for epoch, records in enumerate(run.rollouts, start=1):
        if records.takeover.any():
            recomputed = run.novices[epoch - 1].doubt(records.obs[records.takeover])
            np.testing.assert_allclose(records.interventions(), recomputed, rtol=1e-5, atol=1e-7)
        rate = interventions_per_metre(records)
        assert rate == pytest.approx(records.takeover.sum() / records.distance.sum(dtype=np.float64))


def test_methods_share_n1_and_the_roads(runs: dict[str, MethodRun]):
    first_roads = {name: int(run.rollouts[0].seed[0]) for name, run in runs.items()}
    assert set(first_roads.values()) == {derive_seed(SEED, 1, 0)}
    assert len({id(run.novices[0]) for run in runs.values()}) == 1
    # each method's later novices are trained with their own seeds
    assert len({training_seed(SEED, m, 1) for m in ("bc", "dagger", "hgdagger")} | {training_seed(SEED, None, 0)}) == 4


def test_rollout_epoch_starts_at_one(first_novice: Ensemble):
    with pytest.raises(ConfigError, match="epochs start at 1"):
        rollout_epoch(WORLD, SETUP, MethodSetup("bc"), first_novice, 0, labels=10, max_steps=100, seed=0)
    bc = rollout_epoch(WORLD, SETUP, MethodSetup("bc"), first_novice, 1, labels=10, max_steps=100, seed=0)
    assert np.isnan(bc.novice_action).all()  # bc never consults the novice


def test_interventions_per_metre():
    r = synthetic_records(4, takeover=np.array([True, False, True, False]), distance=np.float32([0.5, 0.5, 0.5, 0.5]))
    assert interventions_per_metre(r) == 1.0  # 2 takeovers over 2 m
    assert np.isnan(interventions_per_metre(Records.empty()))


# --------------------------------------------------------------------------
# configuration errors
# --------------------------------------------------------------------------


def test_protocol_config_names_the_bad_field():
    with pytest.raises(ConfigError, match=r"protocol\.labels_per_epoch must be an integer >= 0, got -1"):
        ProtocolConfig(labels_per_epoch=-1)
    with pytest.raises(ConfigError, match=r"protocol\.seed_labels"):
        ProtocolConfig(seed_labels=0)
    with pytest.raises(ConfigError, match=r"protocol\.epochs"):
        ProtocolConfig(epochs=2.5)
    with pytest.raises(ConfigError, match=r"protocol\.max_steps_per_epoch"):
        ProtocolConfig(max_steps_per_epoch=True)
    with pytest.raises(ConfigError, match=r"protocol\.epochs"):
        ProtocolConfig(epochs=0)
    assert ProtocolConfig(epochs=1, labels_per_epoch=0).labels_per_epoch == 0


def test_method_setup_rejects_unknown_method():
    with pytest.raises(ConfigError, match=r"unknown method 'dagge' \(known: bc, dagger, hgdagger\)"):
        MethodSetup("dagge")


def test_expert_setup_rejects_unknown_preset():
    with pytest.raises(ConfigError, match=r"unknown expert preset 'robot' \(known: ideal, human\)"):
        ExpertSetup(preset="robot").human_config()
    assert ExpertSetup(preset="ideal").human_config() == HUMAN_PRESETS["ideal"]
    explicit = dataclasses.replace(HUMAN_PRESETS["human"], steering_noise=0.0)
    assert ExpertSetup(preset="robot", human=explicit).human_config() == explicit  # explicit overrides the preset


# --------------------------------------------------------------------------
# aggregate and train_novice
# --------------------------------------------------------------------------


def test_aggregate_needs_a_dataset():
    with pytest.raises(DataError, match="at least one dataset"):
        aggregate([])


def test_aggregate_keeps_only_labelled_rows_in_order():
    a = synthetic_records(3, labelled=np.array([True, False, True]), distance=np.float32([1, 2, 3]))
    b = synthetic_records(2, labelled=np.array([False, True]), distance=np.float32([4, 5]), epoch=np.int32([1, 1]))
    d = aggregate([a, b])
    assert list(d.distance) == [1.0, 3.0, 5.0]
    assert list(d.epoch) == [0, 0, 1]
    assert d.labelled.all() and d.n_labels == 3
    assert len(aggregate([synthetic_records(2, labelled=np.zeros(2, bool))])) == 0


def test_train_novice_refuses_a_dataset_without_labels():
    with pytest.raises(DataError, match="no labelled rows"):
        train_novice(synthetic_records(5, labelled=np.zeros(5, bool)), ENSEMBLE)
    with pytest.raises(DataError, match="no labelled rows"):
        train_novice(Records.empty(), ENSEMBLE)
