"""The novice's float64 inference mirror: one observation at a time, or many rows at once with
the very same arithmetic.

The weights are folded so that few numpy calls run per observation: (a) the input
normalisation goes into the first layer, (b) the last layer, the ensemble mean, its
de-normalisation and the deviations from it into one matrix G, so that y = G h + g holds
[mean action; M*A deviations in normalised units]; the variances are then S (dev * dev) and
the doubt sqrt(var . var) (see hgd.novice.ensemble for the estimators).

`rows` evaluates a batch bit for bit as `one` evaluates each of its rows: every product is a
stacked matmul, which numpy runs as one BLAS gemv (or dot) per row with the weights and
strides of the single call, so each output is summed in the same order. A (B, n) @ (n, k)
gemm would not be: BLAS blocks and vectorises its sums differently (tests/test_batch.py checks
the equality on several architectures and both activations).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from hgd.errors import DataError
from hgd.novice.config import check_finite, input_scale


class NonFiniteOutput(DataError):
    """The novice's action or doubt is not finite (or beyond 1e154) for a finite observation: its
    weights or normalisation are out of range (a checkpoint that loads, with a valid checksum, may
    still hold such numbers). Refused rather than driven with or recorded."""

    def __init__(self, row: int | None = None) -> None:
        where = "" if row is None else f" (observation row {row})"
        super().__init__(f"the novice's action or doubt is not finite{where} for a finite observation: its weights "
                         "or normalisation are out of range")


def _block_diagonal(blocks: np.ndarray) -> np.ndarray:
    """(M, r, c) -> the (M*r, M*c) block-diagonal matrix with blocks[m] as block m."""
    m, r, c = blocks.shape
    out = np.zeros((m, r, m, c), dtype=blocks.dtype)
    out[np.arange(m), :, np.arange(m), :] = blocks
    return out.reshape(m * r, m * c)


class Folded:
    """The folded float64 mirror of float32 weights (M, in_l, out_l) and biases (M, out_l)."""

    def __init__(self, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], obs_mean: np.ndarray,
                 obs_std: np.ndarray, act_mean: np.ndarray, act_std: np.ndarray,
                 activate: Callable[[np.ndarray], np.ndarray]) -> None:
        m, obs_dim, a = weights[0].shape[0], weights[0].shape[1], weights[-1].shape[2]
        self.members, self.act_dim, self.activate = m, a, activate
        f64 = [w.astype(np.float64) for w in weights]
        b64 = [b.astype(np.float64) for b in biases]
        inv_std = input_scale(obs_std)
        shift = obs_mean.astype(np.float64) * inv_std
        # ((x - mu) / std) W + b = x (W / std) + (b - (mu / std) W)
        first_w = (f64[0] * inv_std[None, :, None]).transpose(0, 2, 1).reshape(-1, obs_dim)
        first_b = (b64[0] - np.einsum("i,mio->mo", shift, f64[0])).reshape(-1)
        if len(f64) == 1:  # no hidden layer: the first layer is the last one
            self.first = None
            last_w, last_b = first_w, first_b
        else:
            self.first = (np.ascontiguousarray(first_w), first_b)
            last_w = _block_diagonal(f64[-1].transpose(0, 2, 1))  # (M*A, M*H_last)
            last_b = b64[-1].reshape(-1)
        self.middle = [(np.ascontiguousarray(w.transpose(0, 2, 1)), b[:, :, None]) for w, b in zip(f64[1:-1], b64[1:-1])]
        std = act_std.astype(np.float64)
        mean_rows = np.tile(np.eye(a), (1, m)) / m  # (A, M*A): member mean per output
        centre = np.eye(m * a) - np.tile(mean_rows, (m, 1))  # (M*A, M*A): a_m - mean
        t = np.vstack([mean_rows * std[:, None], centre])
        self.g = np.ascontiguousarray(t @ last_w)
        self.gb = t @ last_b
        self.gb[:a] += act_mean.astype(np.float64)
        self.var = np.tile(np.eye(a) * (std**2 / (m - 1))[:, None], (1, m))  # (A, M*A)

    def one(self, x: np.ndarray, want_doubt: bool) -> tuple[np.ndarray, float | None]:
        """One float64 observation (obs_dim,) -> (mean action, doubt or None)."""
        # x @ x is non-finite iff some entry is (barring overflow past 1e154): one
        # cheap call instead of isfinite + all.
        if not math.isfinite(x @ x):
            check_finite("obs", x[None, :])
        if self.first is None:
            h = x
        else:
            w, b = self.first
            h = w @ x
            h += b
            self.activate(h)
            for w, b in self.middle:
                h = w @ h.reshape(self.members, -1, 1)
                h += b
                self.activate(h)
            h = h.reshape(-1)
        y = self.g @ h
        y += self.gb
        if not math.isfinite(y @ y):  # the mean action and the members' deviations, in one call
            raise NonFiniteOutput()
        a = self.act_dim
        if not want_doubt:
            return y[:a], None
        dev = y[a:]
        var = self.var @ (dev * dev)
        doubt = math.sqrt(var @ var)
        if not math.isfinite(doubt):
            raise NonFiniteOutput()
        return y[:a], doubt

    def rows(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Float64 observations (B, obs_dim) -> (actions (B, A), doubts (B,)), row i bit for bit
        `one(x[i], True)`."""
        check_finite("obs", x)
        n = x.shape[0]
        if self.first is None:
            h = x
        else:
            w, b = self.first
            h = (w @ x[:, :, None])[:, :, 0]
            h += b
            self.activate(h)
            for w, b in self.middle:
                h = w @ h.reshape(n, self.members, -1, 1)
                h += b
                self.activate(h)
                h = h.reshape(n, -1)
        y = (self.g @ h[:, :, None])[:, :, 0]
        y += self.gb
        if not np.isfinite(y).all():
            raise NonFiniteOutput(int(np.flatnonzero(~np.isfinite(y).all(axis=1))[0]))
        a = self.act_dim
        dev = y[:, a:]
        var = (self.var @ (dev * dev)[:, :, None])[:, :, 0]
        doubts = np.sqrt((var[:, None, :] @ var[:, :, None])[:, 0, 0])
        if not np.isfinite(doubts).all():
            raise NonFiniteOutput(int(np.flatnonzero(~np.isfinite(doubts))[0]))
        return y[:, :a], doubts
