"""beta schedules for DAgger: beta_i, the probability that the expert's action is executed in epoch i."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hgd.errors import ConfigError


def _check_unit(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise ConfigError(f"schedule.{name} must lie in [0, 1], got {value!r}")


@dataclass(frozen=True)
class ExponentialSchedule:
    """beta_i = initial * decay**(i - 1): the paper's 0.85, x0.85 per epoch."""

    initial: float = 0.85
    decay: float = 0.85

    def __post_init__(self) -> None:
        _check_unit("initial", self.initial)
        _check_unit("decay", self.decay)

    def __call__(self, epoch: int) -> float:
        return self.initial * self.decay ** (epoch - 1)


@dataclass(frozen=True)
class LinearSchedule:
    """beta falls linearly from `initial` at epoch 1 to `final` at epoch `epochs`."""

    initial: float = 0.85
    final: float = 0.15
    epochs: int = 5

    def __post_init__(self) -> None:
        _check_unit("initial", self.initial)
        _check_unit("final", self.final)
        if not isinstance(self.epochs, int) or self.epochs < 1:
            raise ConfigError(f"schedule.epochs must be a positive integer, got {self.epochs!r}")

    def __call__(self, epoch: int) -> float:
        if self.epochs == 1:
            return self.initial
        frac = min(max((epoch - 1) / (self.epochs - 1), 0.0), 1.0)
        return self.initial + (self.final - self.initial) * frac


@dataclass(frozen=True)
class ConstantSchedule:
    beta: float = 0.5

    def __post_init__(self) -> None:
        _check_unit("beta", self.beta)

    def __call__(self, epoch: int) -> float:
        return self.beta


BetaSchedule = ExponentialSchedule | LinearSchedule | ConstantSchedule

SCHEDULES: dict[str, type] = {"exponential": ExponentialSchedule, "linear": LinearSchedule, "constant": ConstantSchedule}


def make_schedule(kind: str, **params: float) -> BetaSchedule:
    try:
        cls = SCHEDULES[kind]
    except KeyError:
        raise ConfigError(f"unknown schedule.kind {kind!r} (known: {', '.join(SCHEDULES)})") from None
    try:
        return cls(**params)
    except TypeError as exc:
        raise ConfigError(f"schedule {kind!r}: {exc}") from None
