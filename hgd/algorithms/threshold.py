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
    fallback: str | None  # why fewer than the final quarter was not possible, if so


def fit_threshold(interventions: np.ndarray, fraction: float = 0.25) -> ThresholdFit:
    """tau = mean of the final `fraction` of the intervention log I (doubts at takeover, in order).

    The final quarter starts at index floor(0.75 N), as in the paper. With fewer than
    four entries there is no meaningful quarter: tau is then the mean of all entries and
    the result says so in `fallback`. An empty log is an error (no takeovers happened).
    """
    values = np.asarray(interventions, dtype=np.float64).reshape(-1)
    if not 0.0 < fraction <= 1.0:
        raise DataError(f"threshold fraction must lie in (0, 1], got {fraction}")
    if values.size == 0:
        raise DataError("the intervention log I is empty: no takeovers happened, tau cannot be learned")
    bad = ~np.isfinite(values)
    if bad.any():
        raise DataError(f"the intervention log I has a non-finite doubt at entry {int(np.argmax(bad))}")
    n = values.size
    if n < 4:
        return ThresholdFit(float(values.mean()), n, n, f"only {n} intervention(s): tau is the mean of all of them")
    start = math.floor((1.0 - fraction) * n)
    return ThresholdFit(float(values[start:].mean()), n, n - start, None)
