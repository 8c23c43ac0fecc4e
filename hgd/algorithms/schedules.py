"""beta schedules for DAgger: beta_i, the probability that the expert's action is executed in epoch i."""

from __future__ import annotations

from dataclasses import dataclass

from hgd.errors import ConfigError
from hgd.validate import check_ranges, number

# Ranges (hgd.validate): every beta and factor lies in [0, 1]; LinearSchedule.epochs is
# protocol.epochs, so it has that bound (hgd.protocol reads it here)
MAX_EPOCHS = 100


@dataclass(frozen=True)
class ExponentialSchedule:
    """beta_i = initial * decay**(i - 1): the paper's 0.85, x0.85 per epoch."""

    initial: float = number(0.85, 0, 1)  # [0, 1]
    decay: float = number(0.85, 0, 1)  # [0, 1]

    def __post_init__(self) -> None:
        check_ranges(self, "schedule")

    def __call__(self, epoch: int) -> float:
        return self.initial * self.decay ** (epoch - 1)


@dataclass(frozen=True)
class LinearSchedule:
    """beta falls linearly from `initial` at epoch 1 to `final` at epoch `epochs`."""

    initial: float = number(0.85, 0, 1)  # [0, 1]
    final: float = number(0.15, 0, 1)  # [0, 1]
    epochs: int = number(5, 1, MAX_EPOCHS)  # [1, 100]

    def __post_init__(self) -> None:
        check_ranges(self, "schedule")

    def __call__(self, epoch: int) -> float:
        if self.epochs == 1:
            return self.initial
        frac = min(max((epoch - 1) / (self.epochs - 1), 0.0), 1.0)
        return self.initial + (self.final - self.initial) * frac


@dataclass(frozen=True)
class ConstantSchedule:
    beta: float = number(0.5, 0, 1)  # [0, 1]

    def __post_init__(self) -> None:
        check_ranges(self, "schedule")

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
