"""Settings of a novice ensemble (EnsembleConfig), what its training reports (TrainingReport),
and the checks of the arrays that go in (finite, 2-D, normalisable)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from hgd.errors import ConfigError, DataError

STD_FLOOR = 1e-3
"""Smallest standard deviation used to normalise a feature (in its own units), so a
feature that is constant in the data does not divide by zero."""

ACTIVATIONS = ("tanh", "relu")


def _check_int(name: str, value: object, minimum: int) -> int:
    # bool is an int subclass, but `members=True` is surely a mistake.
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"novice.{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ConfigError(f"novice.{name} must be >= {minimum}, got {value}")
    return int(value)


def _check_float(name: str, value: object) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"novice.{name} must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ConfigError(f"novice.{name} must be finite, got {value!r}")
    return float(value)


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
    """

    members: int = 5
    hidden: tuple[int, ...] = (32, 32)
    activation: str = "tanh"
    bootstrap: bool = True
    max_epochs: int = 60
    batch_size: int = 512
    learning_rate: float = 3e-3
    weight_decay: float = 0.0
    validation_fraction: float = 0.1
    patience: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        # Values are checked, then stored as plain Python types (a numpy integer or a
        # list from YAML is accepted), so the config is hashable and JSON-able.
        def store(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        store("members", _check_int("members", self.members, 2))
        if isinstance(self.hidden, (str, bytes)) or not isinstance(self.hidden, Sequence):
            raise ConfigError(f"novice.hidden must be a tuple of layer widths, got {self.hidden!r}")
        store("hidden", tuple(_check_int(f"hidden[{i}]", w, 1) for i, w in enumerate(self.hidden)))
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"novice.activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if not isinstance(self.bootstrap, (bool, np.bool_)):
            raise ConfigError(f"novice.bootstrap must be a bool, got {self.bootstrap!r}")
        store("bootstrap", bool(self.bootstrap))
        store("max_epochs", _check_int("max_epochs", self.max_epochs, 1))
        store("batch_size", _check_int("batch_size", self.batch_size, 1))
        store("learning_rate", _check_float("learning_rate", self.learning_rate))
        if self.learning_rate <= 0:
            raise ConfigError(f"novice.learning_rate must be > 0, got {self.learning_rate}")
        store("weight_decay", _check_float("weight_decay", self.weight_decay))
        if self.weight_decay < 0:
            raise ConfigError(f"novice.weight_decay must be >= 0, got {self.weight_decay}")
        store("validation_fraction", _check_float("validation_fraction", self.validation_fraction))
        if not 0.0 < self.validation_fraction < 1.0:
            raise ConfigError(f"novice.validation_fraction must be in (0, 1), got {self.validation_fraction}")
        store("patience", _check_int("patience", self.patience, 1))
        store("seed", _check_int("seed", self.seed, 0))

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


def normaliser(name: str, array: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column mean and population std (floored at STD_FLOOR), as float32."""
    mean = array.mean(axis=0).astype(np.float32)
    std = np.maximum(array.std(axis=0), STD_FLOOR).astype(np.float32)
    if not (np.isfinite(mean).all() and np.isfinite(std).all()):
        raise DataError(f"{name} is too large to normalise (its mean or std overflows float32)")
    return mean, std
