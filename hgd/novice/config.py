"""Settings of a novice ensemble (EnsembleConfig), what its training reports (TrainingReport),
and the checks of the arrays that go in (finite, 2-D, normalisable)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from hgd.errors import ConfigError, DataError
from hgd.validate import (
    SEED_MAX,
    Range,
    annotated_kinds,
    check_number,
    check_ranges,
    number,
)

STD_FLOOR = 1e-3
"""Smallest standard deviation stored for a feature (in its own units). An observation
feature at the floor is constant in the training data and is not read (input_scale)."""

ACTIVATIONS = ("tanh", "relu")


# Sizes that drive training time and memory (members x layers x width weights, trained each epoch)
MAX_MEMBERS = 64
MAX_LAYERS = 32
WIDTHS = Range(1, 4096)  # units per hidden layer: a 4096 x 4096 layer is 16.8 million weights per member


@dataclass(frozen=True)
class EnsembleConfig:
    """Architecture and training settings of a novice ensemble.

    members: ensemble size M (>= 2: doubt is an unbiased variance across members).
    hidden: hidden-layer widths, shared by all members.
    activation: "tanh" or "relu", after every hidden layer (the output layer is linear).
    bootstrap: each member trains on its own bootstrap resample (n_train draws with
        replacement) of the training split; otherwise all members see the whole split
        and differ only by initialisation and minibatch order.
    max_epochs, batch_size, learning_rate, weight_decay: Adam settings (weight_decay
        is Adam's L2 penalty added to the gradient).
    validation_fraction: share of the rows held out (the same rows for every member)
        for early stopping.
    patience: epochs without improvement of a member's validation loss after which
        that member stops; each member keeps its best-validation weights.
    seed: seeds the split, the bootstrap, the minibatch order and the initialisation.
    Every number's range is beside it (checked by hgd.validate, naming novice.<key>).
    """

    members: int = number(5, 2, MAX_MEMBERS)  # [2, 64]: each member is trained, and run at every step
    hidden: tuple[int, ...] = (32, 32)  # at most MAX_LAYERS = 32 layers, each of [1, 4096] units
    activation: str = "tanh"
    bootstrap: bool = True
    # The fitting rule (issue 33; README "The novice's fitting rule"): every fit runs to early stopping
    # (patience below); max_epochs is only a guard, over 3x the most epochs a converged fit took at this
    # setting in the grid (152). Learning rate and batch size were picked by hgd.novice.selection's rule on
    # seeds 0 and 11 (outside protocol.seeds; benchmarks/bench_fit_grid.py, benchmarks/results/fit_grid.json):
    # the cheapest setting of the grid (lr 3e-3, 1e-2, 3e-2 x batch 512, 2048) whose converged validation loss
    # is within 2 % of the grid's best on D_BC and each method's final D, else the smallest worst ratio to
    # those bests -- the branch that applied: none was within 2 % everywhere; lr 1e-2, batch 512 is at most
    # 8.1 % above the best.
    max_epochs: int = number(500, 1, 10_000)  # [1, 10,000] passes over the data per member
    batch_size: int = number(512, 1, 100_000)  # [1, 100,000] rows per minibatch (held with their activations)
    learning_rate: float = number(1e-2, 0, 1, low_open=True)  # (0, 1]
    weight_decay: float = number(0.0, 0, 1)  # [0, 1]
    validation_fraction: float = number(0.1, 0, 1, low_open=True, high_open=True)  # (0, 1)
    patience: int = number(8, 1, 10_000)  # [1, 10,000] epochs
    seed: int = number(0, 0, SEED_MAX)  # [0, 2**31 - 1]: hgd.protocol.training_seed draws below 2**31

    def __post_init__(self) -> None:
        # Values are checked, then stored as plain Python types (a numpy integer or a
        # list from YAML is accepted), so the config is hashable and JSON-able.
        def store(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        check_ranges(self, "novice")
        kinds = annotated_kinds(type(self))
        for f in fields(self):
            if "range" in f.metadata:
                value = getattr(self, f.name)
                store(f.name, int(value) if int in kinds[f.name] else float(value))
        if isinstance(self.hidden, (str, bytes)) or not isinstance(self.hidden, Sequence) or len(self.hidden) > MAX_LAYERS:
            raise ConfigError(f"novice.hidden must be a tuple of at most {MAX_LAYERS} layer widths, got {self.hidden!r}")
        for i, width in enumerate(self.hidden):
            check_number(f"novice.hidden[{i}]", width, WIDTHS, integer=True)
        store("hidden", tuple(int(width) for width in self.hidden))
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"novice.activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if not isinstance(self.bootstrap, (bool, np.bool_)):
            raise ConfigError(f"novice.bootstrap must be a bool, got {self.bootstrap!r}")
        store("bootstrap", bool(self.bootstrap))

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-able values (hidden as a list)."""
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d


@dataclass(frozen=True)
class TrainingReport:
    """What `Ensemble.fit` did. Losses are mean squared errors in normalised action
    units (each action dimension scaled to unit variance on the training split)."""

    epochs_run: int
    stopped_early: bool  # every member ran out of patience before max_epochs
    best_epoch: tuple[int, ...]  # per member, 1-based epoch whose weights were kept
    best_val_loss: tuple[float, ...]  # per member, validation MSE at best_epoch
    train_loss: tuple[float, ...]  # per member, mean minibatch MSE over best_epoch
    wall_time_s: float
    n_train: int
    n_val: int
    val_loss_history: tuple[float, ...] = field(default=(), repr=False)  # member mean, per epoch


# --------------------------------------------------------------------------- input checks


def as_2d_float(name: str, value: object) -> np.ndarray:
    """A finite 2-D float64 copy of `value`, or DataError naming `name`."""
    if value is None:
        raise DataError(f"{name} is None")
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise DataError(f"{name} must be a numeric array, got dtype {array.dtype}")
    if array.ndim != 2:
        raise DataError(f"{name} must be 2-D (rows, features), got shape {array.shape}")
    if array.shape[0] == 0:
        raise DataError(f"{name} is empty (0 rows)")
    if array.shape[1] == 0:
        raise DataError(f"{name} has 0 columns")
    array = array.astype(np.float64)
    check_finite(name, array)
    return array


def check_finite(name: str, array: np.ndarray) -> None:
    """DataError naming the first row of a 2-D array with a NaN or infinite entry."""
    finite = np.isfinite(array)
    if not finite.all():
        row = int(np.flatnonzero(~finite.all(axis=1))[0])
        raise DataError(f"{name} has a non-finite value (NaN or inf) in row {row}: {array[row].tolist()}")


def input_scale(obs_std: np.ndarray) -> np.ndarray:
    """Float64 factor the centred observation is multiplied by: 1 / std, and 0 for a feature
    whose std is at STD_FLOOR (1e-3 in its own units: constant in the training data to a
    millimetre, a milliradian or a mm/s). A network cannot learn what a feature that did not
    vary means, so it does not read it: lane-centre training rollouts run
    at one speed, and a test start at another speed would otherwise read hundreds of floor-sized
    standard deviations through untrained first-layer weights."""
    std = np.asarray(obs_std, dtype=np.float32)
    return np.where(std > np.float32(STD_FLOOR), 1.0 / std.astype(np.float64), 0.0)


def range_scale(obs_range: object, obs_dim: int) -> np.ndarray:
    """The std an ensemble stores for inputs scaled by their physical range (Ensemble.fit's obs_range):
    half of high - low per feature, float32 (obs_dim,). DataError naming obs_range unless it is a pair
    (low, high) of finite (obs_dim,) arrays with high - low above 2 * STD_FLOOR everywhere."""
    try:
        low, high = (np.asarray(v, dtype=np.float64) for v in obs_range)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise DataError(f"obs_range must be a pair (low, high) of arrays, got {obs_range!r}") from None
    if low.shape != (obs_dim,) or high.shape != (obs_dim,):
        raise DataError(f"obs_range: low and high must have shape ({obs_dim},), got {low.shape} and {high.shape}")
    half = (high - low) / 2
    if not (np.isfinite(half).all() and (half > STD_FLOOR).all()):
        raise DataError(f"obs_range: every feature needs finite low < high (by more than {2 * STD_FLOOR:g}), "
                        f"got low {low.tolist()}, high {high.tolist()}")
    return half.astype(np.float32)


def normaliser(name: str, array: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column mean and population std (floored at STD_FLOOR), as float32."""
    mean = array.mean(axis=0).astype(np.float32)
    std = np.maximum(array.std(axis=0), STD_FLOOR).astype(np.float32)
    if not (np.isfinite(mean).all() and np.isfinite(std).all()):
        raise DataError(f"{name} is too large to normalise (its mean or std overflows float32)")
    return mean, std
