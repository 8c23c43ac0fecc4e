"""Tests of hgd.protocol: one epoch (run_epoch), a method's epochs (run_method) and its tau
(threshold_of) on the tiny protocol of conftest.py (D_BC of 300 labels, the shared N_1), and
the protocol's input checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import synthetic_records

from hgd.algorithms import (
    COLUMNS,
    LinearSchedule,
    Records,
    ThresholdFit,
    derive_seed,
    fit_threshold,
)
from hgd.errors import ConfigError, DataError
from hgd.experts.human import HumanConfig
from hgd.novice.ensemble import Ensemble
from hgd.world.config import WorldConfig
from hgd.protocol import (
    Epoch,
    ExpertSetup,
    MethodRun,
    MethodSetup,
    ProtocolConfig,
    RunConfig,
    aggregate,
    interventions_per_metre,
    make_expert,
    make_gate,
    rollout_epoch,
    run_epoch,
    run_method,
    threshold_of,
    train_novice,
    training_seed,
)

PROTOCOL = ProtocolConfig(seed_labels=300, epochs=2, labels_per_epoch=100, max_steps_per_epoch=3000)
# dagger's beta: 0.9 in epoch 1, 0.1 in epoch 2 (far apart, so 100 coin flips each tell them apart)
DAGGER = MethodSetup("dagger", LinearSchedule(initial=0.9, final=0.1, epochs=2))
METHODS = {"bc": MethodSetup("bc"), "dagger": DAGGER, "hgdagger": MethodSetup("hgdagger")}


def assert_same_rows(a: Records, b: Records) -> None:
    assert len(a) == len(b)
    for name in COLUMNS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=getattr(a, name).dtype.kind == "f"), name


@pytest.fixture(scope="module")
def tiny(tiny_world, tiny_setup, tiny_ensemble, tiny_seed):
    """The arguments every protocol call of this module shares."""
    return dict(world=tiny_world, setup=tiny_setup, protocol=PROTOCOL, ensemble=tiny_ensemble, seed=tiny_seed,
                run=RunConfig(tiny_world, tiny_setup, PROTOCOL, tiny_seed, tiny_ensemble))


@pytest.fixture(scope="module")
def epochs_seen() -> dict[str, list[tuple[int, Epoch]]]:
    """What run_method's on_epoch hook saw, per method."""
    return {name: [] for name in METHODS}


@pytest.fixture(scope="module")
def runs(tiny, tiny_seed_data: Records, tiny_novice: Ensemble, epochs_seen) -> dict[str, MethodRun]:
    return {name: run_method(tiny["run"], m, tiny_seed_data, tiny_novice,
                             on_epoch=lambda i, e, name=name: epochs_seen[name].append((i, e)))
            for name, m in METHODS.items()}


# --------------------------------------------------------------------------
# D_BC and N_1 (conftest's tiny_seed_data, tiny_novice)
# --------------------------------------------------------------------------


def test_seed_data_is_expert_only_epoch_zero(tiny_seed_data: Records, tiny_seed: int):
    assert len(tiny_seed_data) == tiny_seed_data.n_labels == PROTOCOL.seed_labels == 300
    assert tiny_seed_data.expert_in_control.all() and not tiny_seed_data.takeover.any()
    assert (tiny_seed_data.epoch == 0).all()
    assert tiny_seed_data.seed[0] == derive_seed(tiny_seed, 0, 0)


def test_first_novice_is_trained_on_d_bc_with_its_own_seed(tiny_novice: Ensemble, tiny_seed_data: Records,
                                                            tiny_ensemble, tiny_seed: int, tiny_world):
    assert tiny_novice.config == dataclasses.replace(tiny_ensemble, seed=training_seed(tiny_seed, None, 0))
    again, report = train_novice(tiny_seed_data, tiny_novice.config, world=tiny_world)
    assert again.to_bytes() == tiny_novice.to_bytes()  # train_novice is deterministic given the seed
    assert report.n_train + report.n_val == tiny_seed_data.n_labels


# --------------------------------------------------------------------------
# one epoch: rollout -> aggregate -> train
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["bc", "hgdagger"])
def test_run_epoch_aggregates_the_labelled_rollout_and_trains_with_the_epochs_seed(
        name, tiny, tiny_seed_data: Records, tiny_novice: Ensemble):
    method, epoch = METHODS[name], 1  # N_1 on D_BC -> N_2
    gate = make_gate(tiny["world"], tiny["setup"], method, epoch)
    result = run_epoch(tiny["run"], method, gate, tiny_novice, tiny_seed_data, epoch)
    # the rollout is rollout_epoch's for this epoch: the epoch's roads, N_i driving
    expected = rollout_epoch(tiny["run"], make_gate(tiny["world"], tiny["setup"], method, epoch), tiny_novice, epoch)
    assert_same_rows(result.rollout, expected)
    assert (result.rollout.epoch == epoch).all() and result.rollout.seed[0] == derive_seed(tiny["seed"], epoch, 0)
    # D = D_prev u labelled(D_i), D_prev first
    labelled = result.rollout.labelled_only()
    assert len(result.dataset) == result.dataset.n_labels == tiny_seed_data.n_labels + result.rollout.n_labels
    assert_same_rows(result.dataset.select(slice(0, len(tiny_seed_data))), tiny_seed_data)
    assert_same_rows(result.dataset.select(slice(len(tiny_seed_data), None)), labelled)
    if name == "bc":
        assert result.rollout.n_labels == len(result.rollout) == PROTOCOL.labels_per_epoch
    else:  # only the expert's recovery steps are kept
        assert 0 < result.rollout.n_labels < len(result.rollout)
    # N_{i+1}: the ensemble config with the epoch's seed, fitted on D
    assert result.novice.config == dataclasses.replace(tiny["ensemble"], seed=training_seed(tiny["seed"], name, epoch))
    assert result.novice.config.seed != tiny_novice.config.seed
    again, _ = train_novice(result.dataset, result.novice.config, world=tiny["world"])
    assert again.to_bytes() == result.novice.to_bytes()
    assert result.report.n_train + result.report.n_val == len(result.dataset)


def test_run_epoch_takes_a_given_rollout_instead_of_rolling_out(tiny, tiny_seed_data: Records, tiny_novice: Ensemble):
    # a person's session: their records, some rows unlabelled (the novice drove them)
    given = synthetic_records(6, labelled=np.array([True, False, False, True, True, False]),
                              obs=np.arange(42, dtype=np.float32).reshape(6, 7),
                              expert_action=np.tile(np.float32([0.1, 4.5]), (6, 1)), epoch=np.full(6, 1, np.int32))
    result = run_epoch(tiny["run"], MethodSetup("hgdagger"), None, tiny_novice, tiny_seed_data, 1, rollout=given)
    assert result.rollout is given
    assert len(result.dataset) == tiny_seed_data.n_labels + 3
    assert_same_rows(result.dataset.select(slice(300, None)), given.labelled_only())
    assert result.novice.config.seed == training_seed(tiny["seed"], "hgdagger", 1)


# --------------------------------------------------------------------------
# a method's epochs: run_method
# --------------------------------------------------------------------------


def test_bc_and_dagger_grow_the_dataset_by_labels_per_epoch(runs: dict[str, MethodRun], tiny_novice: Ensemble):
    expected = [PROTOCOL.seed_labels + epoch * PROTOCOL.labels_per_epoch for epoch in range(PROTOCOL.epochs + 1)]
    assert expected == [300, 400, 500]
    for name in ("bc", "dagger"):
        run = runs[name]
        assert run.method == name
        assert run.label_counts == expected, name
        assert len(run.novices) == PROTOCOL.epochs + 1 and run.novices[0] is tiny_novice
        assert all(isinstance(n, Ensemble) for n in run.novices)
        assert len(run.rollouts) == PROTOCOL.epochs
        for epoch, records in enumerate(run.rollouts, start=1):
            assert len(records) == records.n_labels == PROTOCOL.labels_per_epoch  # every step is a label
            assert (records.epoch == epoch).all()
        assert run.threshold is None
        assert run.timings["epoch_s"] > 0
    assert runs["bc"].rollouts[0].expert_in_control.all()


def test_run_method_is_the_loop_over_run_epoch(runs: dict[str, MethodRun], epochs_seen, tiny, tiny_seed_data: Records):
    for name, run in runs.items():
        seen = epochs_seen[name]
        assert [i for i, _ in seen] == list(range(1, PROTOCOL.epochs + 1))  # on_epoch sees every epoch, in order
        for i, epoch in seen:
            assert epoch.rollout is run.rollouts[i - 1] and epoch.novice is run.novices[i]
            assert epoch.dataset.n_labels == run.label_counts[i]
            assert epoch.novice.config.seed == training_seed(tiny["seed"], name, i)
        # each epoch's D extends the previous one's
        previous = tiny_seed_data
        for _, epoch in seen:
            assert_same_rows(epoch.dataset.select(slice(0, len(previous))), previous)
            previous = epoch.dataset
    # epoch 2 of hgdagger, rerun from what epoch 1 left, gives the same rollout and N_3
    run, (_, first) = runs["hgdagger"], epochs_seen["hgdagger"][0]
    gate = make_gate(tiny["world"], tiny["setup"], METHODS["hgdagger"], 2)
    again = run_epoch(tiny["run"], METHODS["hgdagger"], gate, run.novices[1], first.dataset, 2)
    assert_same_rows(again.rollout, run.rollouts[1])
    assert again.novice.to_bytes() == run.novices[2].to_bytes()


def test_dagger_expert_share_falls_with_beta(runs: dict[str, MethodRun]):
    shares = [r.expert_in_control.mean() for r in runs["dagger"].rollouts]
    assert shares[0] > shares[1]
    for share, beta in zip(shares, (0.9, 0.1)):
        assert abs(share - beta) < 0.13  # 100 flips: sd <= 0.03
    # the novice drives the non-expert steps: its actions are recorded on every row
    assert np.isfinite(runs["dagger"].rollouts[1].novice_action).all()


def test_hgdagger_dataset_is_the_labelled_rows_gathered(runs: dict[str, MethodRun], tiny_seed_data: Records):
    run = runs["hgdagger"]
    bc_counts = runs["bc"].label_counts
    gathered = np.cumsum([0] + [r.n_labels for r in run.rollouts])
    assert run.label_counts == [tiny_seed_data.n_labels + int(g) for g in gathered]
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
    assert run.threshold == fit_threshold(log) == threshold_of(METHODS["hgdagger"], run.rollouts)
    assert run.threshold.tau > 0  # doubts are non-negative ensemble spreads
    # the logged doubt is N_i's doubt at the takeover observation, N_i being the novice that drove epoch i
    for epoch, records in enumerate(run.rollouts, start=1):
        if records.takeover.any():
            recomputed = run.novices[epoch - 1].doubt(records.obs[records.takeover])
            np.testing.assert_allclose(records.interventions(), recomputed, rtol=1e-5, atol=1e-7)
        rate = interventions_per_metre(records)
        assert rate == pytest.approx(records.takeover.sum() / records.distance.sum(dtype=np.float64))


def test_threshold_of_only_hgdagger_and_none_without_takeovers(runs: dict[str, MethodRun]):
    hg = runs["hgdagger"].rollouts
    # a method that does not fit tau has none, even given a log with takeovers
    assert threshold_of(MethodSetup("bc"), hg) is None and threshold_of(DAGGER, hg) is None
    # an empty log has no tau: no rollouts, or rollouts whose gate never fired
    assert threshold_of(METHODS["hgdagger"], []) is None
    assert threshold_of(METHODS["hgdagger"], runs["bc"].rollouts) is None
    # one takeover is enough
    one = synthetic_records(3, takeover=np.array([False, True, False]), doubt=np.float32([9.0, 0.25, 9.0]))
    assert threshold_of(METHODS["hgdagger"], [one]) == fit_threshold([0.25])


def test_methods_share_n1_and_the_roads(runs: dict[str, MethodRun], tiny_seed: int):
    first_roads = {name: int(run.rollouts[0].seed[0]) for name, run in runs.items()}
    assert set(first_roads.values()) == {derive_seed(tiny_seed, 1, 0)}
    assert len({id(run.novices[0]) for run in runs.values()}) == 1
    # each method's later novices are trained with their own seeds
    seeds = {name: [n.config.seed for n in run.novices[1:]] for name, run in runs.items()}
    assert seeds == {name: [training_seed(tiny_seed, name, i) for i in (1, 2)] for name in runs}
    assert len({s for ss in seeds.values() for s in ss} | {training_seed(tiny_seed, None, 0)}) == 7


def test_rollout_epoch_starts_at_one(tiny_world, tiny_setup, tiny_novice: Ensemble):
    run = RunConfig(tiny_world, tiny_setup, ProtocolConfig(labels_per_epoch=10, max_steps_per_epoch=100), 0)
    gate = make_gate(tiny_world, tiny_setup, MethodSetup("bc"), 1)
    with pytest.raises(ConfigError, match="epochs start at 1"):
        rollout_epoch(run, gate, tiny_novice, 0)
    bc = rollout_epoch(run, gate, tiny_novice, 1)
    assert np.isnan(bc.novice_action).all()  # bc never consults the novice


def test_interventions_per_metre():
    r = synthetic_records(4, takeover=np.array([True, False, True, False]), distance=np.float32([0.5, 0.5, 0.5, 0.5]))
    assert interventions_per_metre(r) == 1.0  # 2 takeovers over 2 m
    assert np.isnan(interventions_per_metre(Records.empty()))


# --------------------------------------------------------------------------
# configuration errors
# --------------------------------------------------------------------------


def test_protocol_config_names_the_bad_field():
    with pytest.raises(ConfigError, match=r"protocol\.labels_per_epoch must lie in \[0, 10000000\], got -1"):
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


def test_expert_setup_takes_its_person_explicitly(tiny_world):
    assert ExpertSetup().human == HumanConfig(reaction_delay=0.2, steering_noise=0.01, wheel_time_constant=0.15,
                                              overcorrection=1.0, authority_window=1.0, lane_change_spread=20.0)
    explicit = HumanConfig(steering_noise=0.0)
    expert = make_expert(tiny_world, ExpertSetup(human=explicit))
    assert expert.config is explicit and expert.delay_steps == 2  # 0.2 s at 10 Hz
    with pytest.raises(TypeError, match="preset"):
        ExpertSetup(preset="ideal")  # type: ignore[call-arg]  # presets live in conf/expert/ only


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


def test_train_novice_refuses_a_dataset_without_labels(tiny_ensemble):
    with pytest.raises(DataError, match="no labelled rows"):
        train_novice(synthetic_records(5, labelled=np.zeros(5, bool)), tiny_ensemble, world=WorldConfig())
    with pytest.raises(DataError, match="no labelled rows"):
        train_novice(Records.empty(), tiny_ensemble, world=WorldConfig())
