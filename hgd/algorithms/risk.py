"""A learned risk estimate for the robot-gated ThriftyDAgger-style gate: P(failure soon | o).

failure_labels marks each recorded step whose next `horizon` steps (this one included, within
its own rollout) hold a collision start, a departure start or a step off the road. RiskModel is
a logistic regression on a quadratic feature map of the standardised observation,
phi(z) = (1, z, z_i z_j for i <= j), z = (o - mean) / std: 36 weights for the 7 features, fitted
by Newton's method (iteratively reweighted least squares) with a small ridge penalty on every
weight but the bias. One observation costs two small matrix-vector products (predict_one):
logit = b + w.z + z.A.z with the quadratic weights folded into a symmetric A.

A sample with a single class (no failure seen, or nothing but failures) gives the constant model
of its smoothed rate (k + 0.5) / (n + 1).
"""

from __future__ import annotations

import math

import numpy as np

from hgd.algorithms.records import Records
from hgd.errors import DataError

RIDGE = 1.0  # L2 penalty on the non-bias weights (standardised features): keeps separable data finite
MAX_ITERATIONS = 50
TOLERANCE = 1e-8  # stop once the largest Newton step is below this


def _segments(records: Records) -> np.ndarray:
    """Row indices where a new rollout starts (epoch, rollout or road seed changes), with len at the end."""
    n = len(records)
    if n == 0:
        return np.array([0])
    change = (np.diff(records.epoch) != 0) | (np.diff(records.rollout) != 0) | (np.diff(records.seed) != 0)
    return np.concatenate(([0], np.flatnonzero(change) + 1, [n]))


def failure_labels(records: Records, horizon: int) -> np.ndarray:
    """1 where a failure (collision start, departure start, off road) happens at this step or within the
    next horizon - 1 steps of the same rollout; a rollout cut short by a budget is read as observed."""
    if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1:
        raise DataError(f"risk horizon must be a positive number of steps, got {horizon!r}")
    event = records.collision_start | records.departure_start | records.off_road
    labels = np.zeros(len(records), dtype=bool)
    bounds = _segments(records)
    for a, b in zip(bounds[:-1], bounds[1:]):
        index = np.arange(a, b)
        # the index of the next event at or after each row (none: out of reach), by a reversed running minimum
        nxt = np.minimum.accumulate(np.where(event[a:b], index, b + horizon)[::-1])[::-1]
        labels[a:b] = nxt - index < horizon
    return labels


def _features(z: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(z.shape[1])
    return np.concatenate([np.ones((z.shape[0], 1)), z, z[:, i] * z[:, j]], axis=1)


class RiskModel:
    """P(failure within the horizon | o) = sigmoid(b + w.z + z.A.z), z the standardised observation."""

    def __init__(self, mean: np.ndarray, std: np.ndarray, bias: float, linear: np.ndarray, quadratic: np.ndarray,
                 positives: int, rows: int) -> None:
        self.mean, self.scale = np.asarray(mean, np.float64), 1.0 / np.asarray(std, np.float64)
        self.bias = float(bias)
        self.linear, self.quadratic = np.asarray(linear, np.float64), np.asarray(quadratic, np.float64)
        self.positives, self.rows = int(positives), int(rows)

    @classmethod
    def fit(cls, obs: np.ndarray, labels: np.ndarray) -> RiskModel:
        """Fit on observations (n, d) and their failure labels (n,); rows with a non-finite feature are left out."""
        x = np.asarray(obs, dtype=np.float64)
        y = np.asarray(labels, dtype=np.float64).reshape(-1)
        if x.ndim != 2 or x.shape[0] != y.shape[0]:
            raise DataError(f"risk model: observations {x.shape} and labels {y.shape} do not match")
        keep = np.isfinite(x).all(axis=1)
        x, y = x[keep], y[keep]
        n, d = x.shape
        if n == 0:
            raise DataError("risk model: no finite observation to fit on")
        mean, std = x.mean(axis=0), x.std(axis=0)
        std = np.where(std > 1e-9, std, 1.0)
        k = int(y.sum())
        size = 1 + d + d * (d + 1) // 2
        weights = np.zeros(size)
        if 0 < k < n:
            phi = _features((x - mean) / std)
            penalty = np.full(size, RIDGE)
            penalty[0] = 0.0
            weights[0] = math.log(k / (n - k))
            for _ in range(MAX_ITERATIONS):
                p = 1.0 / (1.0 + np.exp(-np.clip(phi @ weights, -500, 500)))
                gradient = phi.T @ (p - y) + penalty * weights
                hessian = (phi * (p * (1.0 - p))[:, None]).T @ phi + np.diag(penalty + 1e-9)
                step = np.linalg.solve(hessian, gradient)
                weights -= step
                if np.abs(step).max() < TOLERANCE:
                    break
        else:
            rate = (k + 0.5) / (n + 1.0)
            weights[0] = math.log(rate / (1.0 - rate))
        i, j = np.triu_indices(d)
        quadratic = np.zeros((d, d))
        quadratic[i, j] += weights[1 + d:] / 2
        quadratic[j, i] += weights[1 + d:] / 2
        return cls(mean, std, weights[0], weights[1:1 + d], quadratic, k, n)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Risk of each row of obs (n, d)."""
        z = (np.asarray(obs, dtype=np.float64).reshape(-1, self.mean.size) - self.mean) * self.scale
        logit = self.bias + z @ self.linear + np.einsum("ni,ij,nj->n", z, self.quadratic, z)
        return 1.0 / (1.0 + np.exp(-np.clip(logit, -500, 500)))

    def predict_one(self, obs: np.ndarray) -> float:
        """Risk of one observation (d,), the per-step path."""
        z = (np.asarray(obs, dtype=np.float64) - self.mean) * self.scale
        logit = self.bias + float(z @ (self.linear + self.quadratic @ z))
        return 1.0 / (1.0 + math.exp(-logit)) if logit > -700 else 0.0
