"""The learned risk threshold tau (paper Eq. 4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hgd.errors import DataError


@dataclass(frozen=True)
class ThresholdFit:
    tau: float
    interventions: int  # len(I)
    used: int  # entries averaged
    note: str | None  # a warning when the log is too short for a meaningful quarter
    log: tuple[float, ...] = ()  # I itself, in order


def fit_threshold(interventions: np.ndarray, fraction: float = 0.25) -> ThresholdFit:
    """tau = mean of the final `fraction` of the intervention log I (doubts at takeover, in order).

    The final quarter starts at index floor(0.75 N), as in the paper's Eq. 4, for every
    N >= 1. With fewer than four entries that quarter is a single entry: tau is still
    defined by the formula, and the result says so in `note` (a warning, not a
    different estimator). An empty log is an error (no takeovers happened).
    """
    values = np.asarray(interventions, dtype=np.float64).reshape(-1)
    if not 0.0 < fraction <= 1.0:
        raise DataError(f"threshold fraction must lie in (0, 1], got {fraction}")
    if values.size == 0:
        raise DataError("the intervention log I is empty: no takeovers happened, tau cannot be learned")
    bad = ~np.isfinite(values)
    if bad.any():
        raise DataError(f"the intervention log I has a non-finite doubt at entry {int(np.argmax(bad))}")
    if (values < 0).any():  # a doubt is a norm of variances
        raise DataError(f"the intervention log I has a negative doubt at entry {int(np.argmax(values < 0))}: "
                        f"{values[values < 0][0]}")
    n = values.size
    start = math.floor((1.0 - fraction) * n)
    note = f"only {n} intervention(s): tau rests on the last {n - start}" if n < 4 else None
    return ThresholdFit(float(values[start:].mean()), n, n - start, note, tuple(float(v) for v in values))
