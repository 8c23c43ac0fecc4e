"""Tests of hgd.novice: the stacked-weight MLP ensemble, its doubt and its checkpoints."""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest
import safetensors.numpy
from hypothesis import given, settings
from hypothesis import strategies as st

from hgd.errors import CheckpointError, ConfigError, DataError
from hgd.novice import CHECKPOINT_FORMAT, Ensemble, EnsembleConfig, TrainingReport
from hgd.novice.checkpoint import _digest
from hgd.novice.config import STD_FLOOR, input_scale
from hgd.novice.selection import choose_setting, loss_ratios

OBS_DIM, ACT_DIM = 7, 2
# Small and quick, but enough epochs to fit the synthetic target well (its own learning rate, not the rule's).
FAST = EnsembleConfig(members=5, hidden=(32, 32), max_epochs=40, batch_size=256, learning_rate=3e-3, seed=3)


def target(obs: np.ndarray) -> np.ndarray:
    """A smooth synthetic policy: steering a tanh of a linear map, speed linear."""
    steer = 0.4 * np.tanh(obs @ np.array([-1.0, -0.8, 0.0, 0.3, -0.3, 0.2, -0.2]))
    speed = 20.0 + 3.0 * obs[:, 2] - 1.5 * obs[:, 0]
    return np.stack([steer, speed], axis=1)


def box(n: int, seed: int, centre: float = 0.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, OBS_DIM)) + centre


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    obs = box(3000, seed=0)
    return obs, target(obs)


@pytest.fixture(scope="module")
def fitted(data) -> tuple[Ensemble, TrainingReport]:
    return Ensemble.fit(*data, FAST)


@pytest.fixture(scope="module")
def ensemble(fitted) -> Ensemble:
    return fitted[0]


# --------------------------------------------------------------------------
# shapes and estimators
# --------------------------------------------------------------------------


def test_shapes_single_and_batch(ensemble):
    obs = box(9, seed=1)
    action, doubt = ensemble.act_and_doubt(obs[0])
    assert action.shape == (ACT_DIM,) and action.dtype == np.float64
    assert isinstance(doubt, float)
    assert ensemble.act(obs[0]).shape == (ACT_DIM,)
    assert isinstance(ensemble.doubt(obs[0]), float)
    assert ensemble.member_actions(obs[0]).shape == (5, ACT_DIM)

    actions, doubts = ensemble.act_and_doubt(obs)
    assert actions.shape == (9, ACT_DIM) and doubts.shape == (9,)
    assert ensemble.act(obs).shape == (9, ACT_DIM)
    assert ensemble.doubt(obs).shape == (9,)
    assert ensemble.member_actions(obs).shape == (5, 9, ACT_DIM)
    assert (ensemble.obs_dim, ensemble.act_dim, ensemble.members) == (OBS_DIM, ACT_DIM, 5)

    empty_actions, empty_doubts = ensemble.act_and_doubt(np.zeros((0, OBS_DIM)))
    assert empty_actions.shape == (0, ACT_DIM) and empty_doubts.shape == (0,)


def test_act_is_mean_of_members_and_doubt_matches_hand_computation(ensemble):
    obs = box(200, seed=2, centre=0.5)
    members = ensemble.member_actions(obs)
    hand_doubt = np.linalg.norm(np.var(members, axis=0, ddof=1), axis=1)
    actions, doubts = ensemble.act_and_doubt(obs)
    np.testing.assert_allclose(actions, members.mean(axis=0), rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(doubts, hand_doubt, rtol=1e-4, atol=1e-12)
    np.testing.assert_array_equal(ensemble.act(obs), actions)
    np.testing.assert_array_equal(ensemble.doubt(obs), doubts)


def test_single_observation_agrees_with_batch(ensemble):
    # Singles run in float64, batches in float32: equal to float32 precision.
    obs = box(20, seed=4, centre=1.0)
    actions, doubts = ensemble.act_and_doubt(obs)
    for i, o in enumerate(obs):
        a, d = ensemble.act_and_doubt(o)
        np.testing.assert_allclose(a, actions[i], rtol=1e-5, atol=1e-5)
        assert d == pytest.approx(doubts[i], rel=1e-4, abs=1e-12)
        np.testing.assert_array_equal(ensemble.act(o), a)
        assert ensemble.doubt(o) == d
    np.testing.assert_allclose(ensemble.member_actions(obs[3]), ensemble.member_actions(obs)[:, 3], atol=1e-5)


def test_doubt_is_zero_when_members_are_identical(ensemble):
    copies = Ensemble(
        weights=[np.repeat(w[:1], ensemble.members, axis=0) for w in ensemble.weights],
        biases=[np.repeat(b[:1], ensemble.members, axis=0) for b in ensemble.biases],
        config=ensemble.config,
        **ensemble.normalisation,
    )
    obs = box(50, seed=5, centre=3.0)
    assert np.all(copies.doubt(obs) < 1e-10)
    assert copies.doubt(obs[0]) < 1e-10
    np.testing.assert_allclose(copies.member_actions(obs), np.broadcast_to(copies.act(obs), (5, 50, 2)), atol=1e-5)


def test_doubt_is_invariant_to_member_order(ensemble):
    order = [3, 1, 4, 0, 2]
    shuffled = Ensemble(
        weights=[w[order] for w in ensemble.weights],
        biases=[b[order] for b in ensemble.biases],
        config=ensemble.config,
        **ensemble.normalisation,
    )
    obs = box(30, seed=6)
    np.testing.assert_allclose(shuffled.doubt(obs), ensemble.doubt(obs), rtol=1e-5)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=OBS_DIM, max_size=OBS_DIM))
def test_doubt_nonnegative_and_finite(ensemble, obs):
    action, doubt = ensemble.act_and_doubt(np.array(obs))
    assert np.isfinite(action).all()
    assert np.isfinite(doubt) and doubt >= 0.0


# --------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------


def test_fit_reaches_low_error(fitted):
    ensemble, report = fitted
    # Normalised-units MSE: 0.01 is 1% of each action's variance.
    assert max(report.best_val_loss) < 0.01
    test_obs = box(2000, seed=7)
    err = (ensemble.act(test_obs) - target(test_obs)) / target(test_obs).std(axis=0)
    assert float(np.mean(err**2)) < 0.01


def test_report_fields(fitted, data):
    _, report = fitted
    assert report.n_train + report.n_val == len(data[0])
    assert report.n_val == round(FAST.validation_fraction * len(data[0]))
    assert 1 <= report.epochs_run <= FAST.max_epochs
    assert len(report.best_val_loss) == len(report.train_loss) == len(report.best_epoch) == FAST.members
    assert all(1 <= e <= report.epochs_run for e in report.best_epoch)
    assert len(report.val_loss_history) == report.epochs_run
    assert report.wall_time_s > 0


def test_fit_is_deterministic(data, ensemble):
    again, _ = Ensemble.fit(*data, FAST)
    for a, b in zip(ensemble.weights + ensemble.biases, again.weights + again.biases):
        np.testing.assert_array_equal(a, b)
    assert again.to_bytes() == ensemble.to_bytes()
    obs = box(10, seed=8)
    np.testing.assert_array_equal(again.act_and_doubt(obs)[1], ensemble.act_and_doubt(obs)[1])

    other, _ = Ensemble.fit(*data, EnsembleConfig(**{**FAST.to_dict(), "seed": 4, "max_epochs": 2}))
    same_seed_short, _ = Ensemble.fit(*data, EnsembleConfig(**{**FAST.to_dict(), "max_epochs": 2}))
    assert not np.array_equal(other.weights[0], same_seed_short.weights[0])


def test_members_differ(ensemble):
    w = ensemble.weights[0]
    assert all(not np.array_equal(w[0], w[m]) for m in range(1, ensemble.members))


def test_doubt_higher_far_from_training_data(ensemble, data):
    # Training obs are uniform on [-1, 1]^7 (std 0.58); these are ~7 std away.
    near = ensemble.doubt(data[0][:1000])
    far = ensemble.doubt(box(1000, seed=9, centre=5.0))
    assert far.mean() > 10 * near.mean()


def test_early_stopping_keeps_best_epoch():
    # Pure noise: validation loss cannot improve for long, so every member stops.
    rng = np.random.default_rng(10)
    obs, actions = rng.normal(size=(600, 3)), rng.normal(size=(600, 1))
    config = EnsembleConfig(members=3, hidden=(16,), max_epochs=300, patience=3, learning_rate=1e-2)
    seen: list[tuple[int, float]] = []
    ensemble, report = Ensemble.fit(obs, actions, config, progress=lambda e, v: seen.append((e, v)))
    assert report.stopped_early and report.epochs_run < 300
    # The last member to stop ran exactly `patience` epochs past its best.
    assert max(report.best_epoch) + config.patience == report.epochs_run
    assert [e for e, _ in seen] == list(range(1, report.epochs_run + 1))
    assert all(isinstance(v, float) for _, v in seen)
    assert (ensemble.obs_dim, ensemble.act_dim) == (3, 1)
    assert ensemble.act(obs[0]).shape == (1,)


@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("hidden", [(), (8,), (8, 8, 8)])
def test_other_architectures(activation, hidden):
    obs = box(400, seed=11)
    config = EnsembleConfig(members=3, hidden=hidden, activation=activation, bootstrap=False, max_epochs=3)
    ensemble, _ = Ensemble.fit(obs, target(obs), config)
    members = ensemble.member_actions(obs[:20])
    np.testing.assert_allclose(ensemble.act(obs[:20]), members.mean(axis=0), rtol=1e-6, atol=1e-5)
    hand = np.linalg.norm(np.var(members, axis=0, ddof=1), axis=1)
    np.testing.assert_allclose(ensemble.doubt(obs[:20]), hand, rtol=1e-4, atol=1e-12)
    assert ensemble.doubt(obs[0]) == pytest.approx(hand[0], rel=1e-4, abs=1e-12)
    assert [w.shape for w in ensemble.weights] == [
        (3, a, b) for a, b in zip((OBS_DIM, *hidden), (*hidden, ACT_DIM))
    ]


def test_constant_feature_is_floored_and_not_read():
    obs = box(300, seed=12)
    obs[:, 4] = 2.5
    ensemble, report = Ensemble.fit(obs, target(obs), EnsembleConfig(members=2, max_epochs=2))
    assert np.isfinite(report.best_val_loss).all()
    assert ensemble.normalisation["obs_std"][4] == np.float32(STD_FLOOR)
    # the feature never varied in training, so another value of it changes neither action nor doubt
    # (with 1 / STD_FLOOR it would read 1,000 standard deviations per unit)
    moved = obs[:10].copy()
    moved[:, 4] = 7.5
    np.testing.assert_array_equal(ensemble.act(moved), ensemble.act(obs[:10]))
    np.testing.assert_array_equal(ensemble.doubt(moved), ensemble.doubt(obs[:10]))
    assert ensemble.act(moved[0]) == pytest.approx(ensemble.act(obs[0]), abs=1e-12)
    # a feature that varies is read
    other = obs[:10].copy()
    other[:, 3] += 1.0
    assert not np.array_equal(ensemble.act(other), ensemble.act(obs[:10]))


def test_input_scale_is_inverse_std_and_zero_at_the_floor():
    std = np.array([2.0, STD_FLOOR, 0.5, 1.5 * STD_FLOOR], dtype=np.float32)
    np.testing.assert_allclose(input_scale(std), [0.5, 0.0, 2.0, 1 / (1.5 * STD_FLOOR)], rtol=1e-6)


# the physical scale (issue 23): each feature divided by half its physical range, centred on the data's mean
RANGE_LOW = np.array([-2.0, -2.0, 0.0, -2.0, -2.0, -2.0, -2.0])
RANGE_HIGH = np.array([2.0, 2.0, 10.0, 2.0, 2.0, 2.0, 2.0])  # feature 2 is a speed in [0, 10] m/s


def nearly_constant_speed(n: int, seed: int, speed_std: float) -> np.ndarray:
    """Hand-made observations: features varying over [-1, 1] except feature 2 (a speed), 4.5 m/s with
    a spread of speed_std (0: constant), as in D_BC where the expert brakes on a few steps."""
    obs = box(n, seed)
    obs[:, 2] = 4.5 + speed_std * np.random.default_rng(seed + 1).standard_normal(n)
    return obs


def test_physical_scale_is_half_the_range_whatever_each_feature_did_in_the_data():
    for speed_std in (0.0, 0.03, 1.0):  # constant, nearly constant, varying
        obs = nearly_constant_speed(400, 20, speed_std)
        obs[:, 6] = 0.25  # and a constant feature of the other kind
        ensemble, _ = Ensemble.fit(obs, target(obs), EnsembleConfig(members=2, max_epochs=2),
                                   obs_range=(RANGE_LOW, RANGE_HIGH))
        norm = ensemble.normalisation
        # the scale: (high - low) / 2 by hand, [2, 2, 5, 2, 2, 2, 2], not the spread (0, 0.03 or 1 for speed)
        np.testing.assert_array_equal(norm["obs_std"], np.float32([2, 2, 5, 2, 2, 2, 2]))
        assert norm["obs_mean"][6] == np.float32(0.25)  # the centre: the data's mean
        if speed_std == 0.0:
            assert norm["obs_mean"][2] == np.float32(4.5)


def test_a_constant_features_value_leaves_the_trained_weights_unchanged():
    """Centred on its own value, a constant feature reaches the network as exactly 0: it gets no gradient,
    so the weights are the same bits whatever value it held."""
    config = EnsembleConfig(members=2, hidden=(8,), max_epochs=3)
    obs = nearly_constant_speed(300, 21, 0.0)
    other = obs.copy()
    other[:, 2] = 3.0
    a, _ = Ensemble.fit(obs, target(box(300, 21)), config, obs_range=(RANGE_LOW, RANGE_HIGH))
    b, _ = Ensemble.fit(other, target(box(300, 21)), config, obs_range=(RANGE_LOW, RANGE_HIGH))
    for wa, wb in zip(a.weights + a.biases, b.weights + b.biases):
        np.testing.assert_array_equal(wa, wb)
    np.testing.assert_array_equal(a.act(obs[:5]), b.act(other[:5]))


def steering_moves(ensemble: Ensemble, obs: np.ndarray, feature: int, by: float) -> float:
    """Mean |change of the steering output| when `feature` of every row moves by `by`."""
    moved = obs.copy()
    moved[:, feature] += by
    return float(np.abs(ensemble.act(moved)[:, 0] - ensemble.act(obs)[:, 0]).mean())


@pytest.mark.parametrize("speed_std", [0.0, 0.03])
def test_a_nearly_constant_feature_moves_the_output_no_more_than_a_trained_one(speed_std):
    """The issue's world: speed's spread in D_BC 0.03 m/s; a test start at 5 m/s, 1 m/s from the training
    speed (a fifth of speed's half range). With the physical scale that move changes the steering no more
    than moving a feature the steering was trained on (y, feature 0) by a fifth of its half range; with the
    data's spread (the old rule) it read 1 / 0.03 = 33 standard deviations and moved the steering more
    (measured: 0.005 against 0.11 for y's move; 0.14 under the old rule)."""
    obs = nearly_constant_speed(3000, 22, speed_std)
    actions = target(np.where(np.arange(OBS_DIM) == 2, 0.0, obs))  # the actions do not depend on the speed
    physical, _ = Ensemble.fit(obs, actions, FAST, obs_range=(RANGE_LOW, RANGE_HIGH))
    test = obs[:500]
    speed_move, trained_move = steering_moves(physical, test, 2, 1.0), steering_moves(physical, test, 0, 0.4)
    assert speed_move <= trained_move
    if speed_std > 0:
        spread, _ = Ensemble.fit(obs, actions, FAST)
        assert steering_moves(spread, test, 2, 1.0) > steering_moves(spread, test, 0, 0.4)


def test_obs_range_is_checked_before_training():
    obs = box(50, 23)
    for bad, match in (((RANGE_LOW[:3], RANGE_HIGH[:3]), "shape"), ((RANGE_HIGH, RANGE_LOW), "low < high"),
                       (5.0, "pair")):
        with pytest.raises(DataError, match=f"obs_range.*{match}|{match}.*obs_range|obs_range"):
            Ensemble.fit(obs, target(obs), EnsembleConfig(members=2, max_epochs=1), obs_range=bad)


def test_the_protocols_novice_reads_speed_no_more_than_its_lateral_position(tiny_novice, tiny_seed_data, tiny_world):
    """N_1 of the tiny protocol: D_BC's speed is constant (4.5 m/s). A start at 5 m/s (a tenth of speed's
    half range, env.max_speed / 2) moves its steering no more than a tenth of y's half range (the road's)."""
    obs = tiny_seed_data.obs[::3].astype(np.float64)
    assert np.ptp(tiny_seed_data.obs[:, 2]) == 0.0
    half = tiny_world.half_width
    lateral = obs.copy()
    lateral[:, 0] += 0.1 * half
    lateral[:, 3] -= 0.1 * half
    lateral[:, 4] += 0.1 * half
    trained = float(np.abs(tiny_novice.act(lateral)[:, 0] - tiny_novice.act(obs)[:, 0]).mean())
    assert steering_moves(tiny_novice, obs, 2, 0.1 * tiny_world.max_speed / 2) <= trained
    np.testing.assert_array_equal(tiny_novice.normalisation["obs_std"][2], np.float32(tiny_world.max_speed / 2))


# --------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------


def _header(data: bytes) -> dict:
    n = int.from_bytes(data[:8], "little")
    return json.loads(data[8 : 8 + n])


def _rewrite(data: bytes, meta_edit=None, tensors_edit=None) -> bytes:
    """Re-save a checkpoint with its metadata JSON and/or tensors changed."""
    key, raw = next(iter(_header(data)["__metadata__"].items()))
    meta, tensors = json.loads(raw), safetensors.numpy.load(data)
    if meta_edit:
        meta_edit(meta)
    if tensors_edit:
        tensors_edit(tensors)
        meta["tensors_sha256"] = _digest(tensors)  # so the edit, not the checksum, is what fails
    return safetensors.numpy.save(tensors, metadata={key: json.dumps(meta)})


def test_checkpoint_round_trip_is_identical(ensemble):
    data = ensemble.to_bytes()
    loaded = Ensemble.from_bytes(data, expected_obs_dim=OBS_DIM)
    assert loaded.config == ensemble.config
    assert loaded.to_bytes() == data
    for name, value in ensemble.normalisation.items():
        np.testing.assert_array_equal(loaded.normalisation[name], value)
    obs = box(100, seed=13, centre=2.0)
    for a, b in zip(loaded.act_and_doubt(obs), ensemble.act_and_doubt(obs)):
        np.testing.assert_array_equal(a, b)
    assert loaded.act_and_doubt(obs[0])[1] == ensemble.act_and_doubt(obs[0])[1]
    np.testing.assert_array_equal(loaded.member_actions(obs), ensemble.member_actions(obs))
    meta = json.loads(next(iter(_header(data)["__metadata__"].values())))
    assert meta["format"] == CHECKPOINT_FORMAT and meta["obs_dim"] == OBS_DIM and meta["act_dim"] == ACT_DIM


def test_checkpoint_accepts_bytearray_and_memoryview(ensemble):
    data = ensemble.to_bytes()
    for wrapped in (bytearray(data), memoryview(data)):
        assert Ensemble.from_bytes(wrapped).to_bytes() == data


@pytest.mark.parametrize(
    "mangle, message",
    [
        (lambda d: b"", "truncated"),
        (lambda d: d[:5], "truncated"),
        (lambda d: d[: len(d) // 2], "truncated"),
        (lambda d: d[:-7], "truncated"),
        (lambda d: b"not a checkpoint at all, just some text", "checkpoint"),
        (lambda d: d[:8] + b"[" + d[9:], "header"),
        (lambda d: d[:-3] + bytes([d[-3] ^ 0x10]) + d[-2:], "sha256"),
        (lambda d: d[:8] + d[8:40].replace(b'"', b"'") + d[40:], "header"),
        (lambda d: bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8)), "checkpoint"),
    ],
)
def test_corrupt_or_truncated_checkpoint(ensemble, mangle, message):
    with pytest.raises(CheckpointError, match=message):
        Ensemble.from_bytes(mangle(ensemble.to_bytes()))


def test_checkpoint_wrong_version(ensemble):
    data = _rewrite(ensemble.to_bytes(), meta_edit=lambda m: m.update(format=CHECKPOINT_FORMAT + 1))
    with pytest.raises(CheckpointError, match="format version"):
        Ensemble.from_bytes(data)


def test_checkpoint_wrong_expected_obs_dim(ensemble):
    with pytest.raises(CheckpointError, match="obs_dim=7, expected 9"):
        Ensemble.from_bytes(ensemble.to_bytes(), expected_obs_dim=9)


def test_checkpoint_missing_tensor(ensemble):
    data = _rewrite(ensemble.to_bytes(), tensors_edit=lambda t: t.pop("layers.1.bias"))
    with pytest.raises(CheckpointError, match=r"missing \['layers.1.bias'\]"):
        Ensemble.from_bytes(data)


def test_checkpoint_shape_mismatch(ensemble):
    def shrink(t):
        t["layers.1.weight"] = np.ascontiguousarray(t["layers.1.weight"][:, :, :16])

    with pytest.raises(CheckpointError, match=r"weights\[1\] has shape"):
        Ensemble.from_bytes(_rewrite(ensemble.to_bytes(), tensors_edit=shrink))


def test_checkpoint_bad_metadata(ensemble):
    data = ensemble.to_bytes()
    with pytest.raises(CheckpointError, match="config"):
        Ensemble.from_bytes(_rewrite(data, meta_edit=lambda m: m["config"].update(members=0)))
    with pytest.raises(CheckpointError, match="metadata"):
        Ensemble.from_bytes(_rewrite(data, meta_edit=lambda m: m.pop("normalisation")))
    with pytest.raises(CheckpointError, match="obs_std"):
        Ensemble.from_bytes(_rewrite(data, meta_edit=lambda m: m["normalisation"].update(obs_std=[0.0] * 7)))
    with pytest.raises(CheckpointError, match="float32"):
        Ensemble.from_bytes(
            _rewrite(data, tensors_edit=lambda t: t.update({"layers.0.bias": t["layers.0.bias"].astype(np.float64)}))
        )
    with pytest.raises(CheckpointError, match="bytes"):
        Ensemble.from_bytes("a string")  # type: ignore[arg-type]


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("members", 0),
        ("members", 1),
        ("members", 2.5),
        ("members", True),
        ("hidden", (32, 0)),
        ("hidden", (-4,)),
        ("hidden", "32"),
        ("activation", "sigmoid"),
        ("bootstrap", "yes"),
        ("max_epochs", 0),
        ("batch_size", 0),
        ("learning_rate", 0.0),
        ("learning_rate", float("nan")),
        ("weight_decay", -1e-4),
        ("validation_fraction", 0.0),
        ("validation_fraction", 1.0),
        ("patience", 0),
        ("seed", -1),
    ],
)
def test_config_errors_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        EnsembleConfig(**{field: value})


def test_config_stores_plain_types():
    config = EnsembleConfig(hidden=[16, np.int64(8)], members=np.int32(3), bootstrap=np.bool_(False))
    assert config == EnsembleConfig(hidden=(16, 8), members=3, bootstrap=False)
    assert hash(config) == hash(EnsembleConfig(hidden=(16, 8), members=3, bootstrap=False))
    assert EnsembleConfig(**json.loads(json.dumps(config.to_dict()))) == config


def _bad_fit(obs, actions, config=EnsembleConfig(members=2, max_epochs=1)):
    return Ensemble.fit(obs, actions, config)


OBS, ACTS = box(50, seed=14), target(box(50, seed=14))


@pytest.mark.parametrize(
    "obs, actions, message",
    [
        (np.zeros((0, 7)), np.zeros((0, 2)), "observations is empty"),
        (OBS, np.zeros((0, 2)), "actions is empty"),
        (OBS[0], ACTS, "observations must be 2-D"),
        (OBS, ACTS[:, 0], "actions must be 2-D"),
        (np.zeros((50, 0)), ACTS, "observations has 0 columns"),
        (OBS, ACTS[:49], "observations has 50 rows but actions has 49"),
        (OBS.astype(str), ACTS, "observations must be a numeric array"),
        (None, ACTS, "observations is None"),
        (OBS[:3], ACTS[:3], "too few"),
    ],
)
def test_fit_data_errors_name_the_array(obs, actions, message):
    with pytest.raises(DataError, match=message):
        _bad_fit(obs, actions)


@pytest.mark.parametrize("array, bad", [("observations", np.nan), ("actions", np.inf), ("actions", -np.inf)])
def test_fit_non_finite_names_array_and_row(array, bad):
    obs, actions = OBS.copy(), ACTS.copy()
    (obs if array == "observations" else actions)[17, 1] = bad
    with pytest.raises(DataError, match=rf"{array} has a non-finite value .* in row 17"):
        _bad_fit(obs, actions)


def test_fit_rejects_bad_config_type():
    with pytest.raises(ConfigError, match="EnsembleConfig"):
        Ensemble.fit(OBS, ACTS, {"members": 5})  # type: ignore[arg-type]


def test_inference_input_errors(ensemble):
    for bad in (np.zeros(6), np.zeros((3, 8)), np.zeros((2, 3, 7)), np.float64(1.0)):
        for method in (ensemble.act, ensemble.doubt, ensemble.act_and_doubt, ensemble.member_actions):
            with pytest.raises(DataError, match=r"obs must have shape \(7,\) or \(batch, 7\)"):
                method(bad)
    batch = box(5, seed=15)
    batch[3, 0] = np.nan
    with pytest.raises(DataError, match="obs has a non-finite value .* in row 3"):
        ensemble.doubt(batch)
    with pytest.raises(DataError, match="obs has a non-finite value .* in row 0"):
        ensemble.act_and_doubt(batch[3])
    with pytest.raises(DataError, match="obs has a non-finite value"):
        ensemble.act(np.full(7, np.inf))
    with pytest.raises(DataError, match="obs must be a numeric array"):
        ensemble.act(["a"] * 7)


def test_constructor_checks_shapes(ensemble):
    kwargs = dict(config=ensemble.config, **ensemble.normalisation)
    with pytest.raises(DataError, match="needs 3 layers"):
        Ensemble(ensemble.weights[:2], ensemble.biases[:2], **kwargs)
    with pytest.raises(DataError, match=r"biases\[0\] has shape"):
        Ensemble(ensemble.weights, [b[:, :3] for b in ensemble.biases], **kwargs)
    bad_norm = {**ensemble.normalisation, "act_std": np.ones(3, np.float32)}
    with pytest.raises(DataError, match="act_std has shape"):
        Ensemble(ensemble.weights, ensemble.biases, config=ensemble.config, **bad_norm)


def test_ensemble_is_immutable(ensemble):
    with pytest.raises(ValueError):
        ensemble.weights[0][0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        ensemble.normalisation["obs_mean"][0] = 1.0


def test_a_novice_whose_outputs_are_not_finite_is_refused_not_driven(tiny_seed_data):
    """A checkpoint that loads (a valid checksum) may hold absurd numbers: the novice's action or
    doubt then overflows. No inference path returns a non-finite value: each refuses, naming the cause."""
    from hgd.novice.folded import NonFiniteOutput

    rng = np.random.default_rng(0)
    obs = tiny_seed_data.obs[:8]
    sizes = (7, 16, 16, 2)
    config = EnsembleConfig(members=3, hidden=(16, 16), activation="relu")

    def ensemble(scale: float) -> Ensemble:
        weights = [(rng.normal(size=(3, a, b)) * scale).astype(np.float32) for a, b in zip(sizes[:-1], sizes[1:])]
        biases = [np.zeros((3, b), dtype=np.float32) for b in sizes[1:]]
        saved = Ensemble(weights, biases, np.zeros(7), np.full(7, 2.0), np.array([0.0, 6.0]), np.array([0.15, 0.5]),
                         config)
        return Ensemble.from_bytes(saved.to_bytes())  # it loads

    calls = {"float64": lambda e: e.act_and_doubt(obs[0]), "float64 rows": lambda e: e.act_and_doubt_rows(obs),
             "float32 batch": lambda e: e.act_and_doubt(obs), "float32 doubt": lambda e: e.doubt(obs)}
    # weights of 1e13 a layer: float32 arithmetic overflows (3e38), float64's does not; of 1e30: both do
    for scale, overflowing in ((1e13, {"float32 batch", "float32 doubt"}), (1e30, set(calls))):
        broken = ensemble(scale)
        for name, call in calls.items():
            if name in overflowing:
                with pytest.raises(NonFiniteOutput, match="not finite .*weights or normalisation are out of range"):
                    call(broken)
            else:
                out = call(broken)
                assert all(np.isfinite(v).all() for v in out), name
    assert isinstance(NonFiniteOutput(), DataError)


# --------------------------------------------------------------------------
# early stopping and the fitting rule's choice (issue 33)
# --------------------------------------------------------------------------


def test_early_stopping_keeps_the_weights_of_the_epoch_of_least_validation_loss():
    """A bias-only net (inputs all 0) pulled towards a training target far away: Adam's steps are then lr
    each, so the output after epoch t is 0.1 t, and validation rows labelled 0.52 are fitted best at
    epoch 5 and worse at every epoch after it; patience 3 stops the fit at epoch 8, keeping epoch 5's weights."""
    import torch

    from hgd.novice.training import _early_stopped_fit

    members, rows = 2, 64
    layers = [(torch.zeros(members, 1, 1, requires_grad=True), torch.zeros(members, 1, 1, requires_grad=True))]
    data = SimpleNamespace(x_train=torch.zeros(rows, 1), y_train=torch.full((rows, 1), 1000.0),
                           x_val=torch.zeros(8, 1), y_val=torch.full((8, 1), 0.52))
    config = EnsembleConfig(members=members, hidden=(), batch_size=rows, learning_rate=0.1, patience=3, max_epochs=50)
    params = [p for layer in layers for p in layer]
    snapshots: dict[int, list[torch.Tensor]] = {}

    def snapshot(epoch: int, _val: float) -> None:
        snapshots[epoch] = [p.detach().clone() for p in params]

    member_rows = np.broadcast_to(np.arange(rows), (members, rows))
    fit = _early_stopped_fit(layers, data, member_rows, np.random.default_rng(0), config, snapshot)
    outputs = [float(snapshots[e][1][0, 0, 0]) for e in range(1, fit.epoch + 1)]
    np.testing.assert_allclose(outputs, 0.1 * np.arange(1, 9), rtol=1e-3)  # the construction holds
    assert fit.epoch == 8 and not fit.active.any()
    assert fit.best_epoch.tolist() == [5, 5]
    for kept, at_5, at_end in zip(fit.best_params, snapshots[5], snapshots[8]):
        assert torch.equal(kept, at_5)
    assert not torch.equal(fit.best_params[1], snapshots[8][1])
    np.testing.assert_allclose(fit.best_val, (outputs[4] - 0.52) ** 2, rtol=1e-5)


def test_ensemble_fit_returns_each_members_weights_of_its_best_epoch():
    """On a tiny noisy dataset that the members overfit, the fit's kept weights of each member are those
    a fit of the same seed stopped at that member's best epoch ends with (its epochs are the same)."""
    rng = np.random.default_rng(12)
    obs = rng.normal(size=(80, 3))
    actions = obs[:, :1] + rng.normal(scale=1.0, size=(80, 1))
    config = EnsembleConfig(members=2, hidden=(32,), batch_size=16, learning_rate=3e-2, patience=5, max_epochs=200)
    ensemble, report = Ensemble.fit(obs, actions, config)
    assert report.stopped_early and max(report.best_epoch) + config.patience == report.epochs_run
    for m, best in enumerate(report.best_epoch):
        short, short_report = Ensemble.fit(obs, actions, dataclasses.replace(config, max_epochs=best))
        assert short_report.best_epoch[m] == best
        for kept, at_best in zip((*ensemble.weights, *ensemble.biases), (*short.weights, *short.biases)):
            np.testing.assert_array_equal(kept[m], at_best[m])


GRID_LOSSES = {  # converged validation loss per dataset of three hand-made settings
    "slow": {"D_BC": 1.00, "dagger": 2.00, "hgdagger": 3.00},
    "middle": {"D_BC": 1.01, "dagger": 2.03, "hgdagger": 3.05},
    "fast": {"D_BC": 1.10, "dagger": 2.00, "hgdagger": 3.00},
}


def test_the_rule_takes_the_cheapest_setting_within_2_percent_everywhere():
    costs = {"slow": 30.0, "middle": 20.0, "fast": 10.0}  # fast is cheapest but 10 % off on D_BC
    choice = choose_setting(GRID_LOSSES, costs)
    assert (choice.setting, choice.branch, choice.within) == ("middle", "within", ("slow", "middle"))
    assert choice.worst_ratio == pytest.approx(3.05 / 3.00) and choice.cost == 20.0
    assert loss_ratios(GRID_LOSSES)["fast"]["D_BC"] == pytest.approx(1.10)
    # a looser tolerance lets the cheapest in
    assert choose_setting(GRID_LOSSES, costs, tolerance=0.10).setting == "fast"


def test_where_no_setting_is_within_2_percent_everywhere_the_rule_takes_the_smallest_worst_ratio():
    losses = {  # batch 4,096 fits HG-DAgger's D best but D_BC badly (issue 33's seed 3), none within 2 %
        "lr 3e-2, batch 4096": {"D_BC": 0.0299, "hgdagger": 0.132},
        "lr 1e-2, batch 512": {"D_BC": 0.0236, "hgdagger": 0.162},
        "lr 1e-2, batch 2048": {"D_BC": 0.0250, "hgdagger": 0.140},
    }
    costs = {"lr 3e-2, batch 4096": 1.0, "lr 1e-2, batch 512": 2.0, "lr 1e-2, batch 2048": 3.0}
    choice = choose_setting(losses, costs)
    assert (choice.setting, choice.branch, choice.within) == ("lr 1e-2, batch 2048", "minimax", ())
    assert choice.worst_ratio == pytest.approx(max(0.0250 / 0.0236, 0.140 / 0.132))


def test_the_rule_refuses_a_grid_it_cannot_compare():
    with pytest.raises(DataError, match="empty"):
        choose_setting({}, {})
    with pytest.raises(DataError, match="fitted on"):
        choose_setting({"a": {"D_BC": 1.0}, "b": {"dagger": 1.0}}, {"a": 1.0, "b": 1.0})
    with pytest.raises(DataError, match="positive and finite"):
        choose_setting({"a": {"D_BC": float("nan")}}, {"a": 1.0})
    with pytest.raises(DataError, match="costs"):
        choose_setting({"a": {"D_BC": 1.0}}, {"b": 1.0})
