"""Novice policy: an ensemble of small MLPs with stacked weights, and its doubt.

The ensemble maps an observation o (obs_dim floats) to an action a (act_dim floats).
All M members share one architecture; layer l keeps its weights as one array of
shape (M, in_l, out_l), so one forward pass evaluates every member at once.

Estimators (all computed from the M member outputs a_1(o) .. a_M(o), in the
ORIGINAL action units, i.e. after de-normalisation):

* action   a_N(o) = (1/M) sum_m a_m(o)                       (ensemble mean)
* variance v_j(o) = 1/(M-1) sum_m (a_m,j(o) - a_N,j(o))^2    (unbiased, ddof=1, per output j)
* doubt    d_N(o) = ||v(o)||_2 = sqrt(sum_j v_j(o)^2)        (L2 norm of diag(C))

Training is torch (Adam, minibatches, every member stepped in the same step; see
hgd.novice.training, imported only to train). Inference runs on numpy mirrors of the same weights (float32 for batches, float64
for one observation), because torch's per-operation overhead (several
microseconds) would dominate a one-observation call. The settings are
hgd.novice.config.EnsembleConfig; the checkpoint bytes are hgd.novice.checkpoint's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hgd.errors import CheckpointError, ConfigError, DataError
from hgd.novice import checkpoint
from hgd.novice.config import EnsembleConfig, TrainingReport, check_finite, input_scale
from hgd.novice.folded import Folded, NonFiniteOutput

__all__ = ["Ensemble", "EnsembleConfig", "TrainingReport"]

# Rows per chunk at inference: large enough to amortise numpy call overhead, small
# enough that the (M*H, chunk) float32 hidden activations stay in cache (measured).
_CHUNK = 8192


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float32, copy=True)
    a.flags.writeable = False
    return a


class Ensemble:
    """M MLPs with stacked weights; see the module docstring for the estimators.

    Immutable: the float32 weights and normalisers are read-only copies, and the
    numpy inference mirror (transposed, first layer flattened over members) is
    derived from them once in the constructor, so it cannot fall out of sync.

    Build one with `Ensemble.fit`, `Ensemble.from_bytes`, or directly from arrays:
    weights[l] of shape (M, in_l, out_l), biases[l] of shape (M, out_l), with
    in_0 = obs_dim, out_last = act_dim and the hidden widths of `config`.
    """

    def __init__(
        self,
        weights: Sequence[np.ndarray],
        biases: Sequence[np.ndarray],
        obs_mean: np.ndarray,
        obs_std: np.ndarray,
        act_mean: np.ndarray,
        act_std: np.ndarray,
        config: EnsembleConfig,
    ) -> None:
        if not isinstance(config, EnsembleConfig):
            raise ConfigError(f"config must be an EnsembleConfig, got {type(config).__name__}")
        n_layers = len(config.hidden) + 1
        if len(weights) != n_layers or len(biases) != n_layers:
            raise DataError(
                f"config.hidden={config.hidden} needs {n_layers} layers, got "
                f"{len(weights)} weights and {len(biases)} biases"
            )
        weights = [_frozen(w) for w in weights]
        biases = [_frozen(b) for b in biases]
        for i, w in enumerate(weights):
            if w.ndim != 3:
                raise DataError(f"weights[{i}] must be 3-D (members, in, out), got shape {w.shape}")
        m = config.members
        obs_dim, act_dim = weights[0].shape[1], weights[-1].shape[2]
        sizes = (obs_dim, *config.hidden, act_dim)
        for i, (w, b) in enumerate(zip(weights, biases)):
            if w.shape != (m, sizes[i], sizes[i + 1]) or min(w.shape) < 1:
                expected = f"(members={m}, {sizes[i]}, {sizes[i + 1]})"
                raise DataError(f"weights[{i}] has shape {w.shape}, expected {expected}")
            if b.shape != (m, sizes[i + 1]):
                raise DataError(f"biases[{i}] has shape {b.shape}, expected ({m}, {sizes[i + 1]})")
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise DataError(f"layer {i} has non-finite weights or biases")
        norms = {"obs_mean": obs_mean, "obs_std": obs_std, "act_mean": act_mean, "act_std": act_std}
        for name, value in list(norms.items()):
            value = _frozen(value)
            dim = obs_dim if name.startswith("obs") else act_dim
            if value.shape != (dim,):
                raise DataError(f"{name} has shape {value.shape}, expected ({dim},)")
            if not np.isfinite(value).all() or (name.endswith("std") and (value <= 0).any()):
                raise DataError(f"{name} must be finite{' and > 0' if name.endswith('std') else ''}")
            norms[name] = value

        self._config = config
        self._weights = tuple(weights)
        self._biases = tuple(biases)
        self._obs_mean = norms["obs_mean"]
        self._obs_std = norms["obs_std"]
        self._act_mean = norms["act_mean"]
        self._act_std = norms["act_std"]
        self._obs_dim = obs_dim
        self._act_dim = act_dim
        self._members = m
        self._build_mirror()

    def _build_mirror(self) -> None:
        """Derive the two inference caches from the canonical float32 weights.

        Batches (float32, for throughput): activations are laid out (M, width, B),
        batch last, so every reshape is free and each layer is one (batched) matmul;
        the first layer, whose input all members share, is a single
        (M*H0, obs_dim) @ (obs_dim, B) product.

        One observation (float64: observations arrive as float64, so nothing is
        cast): numpy's per-call overhead (~0.5-1 us) dominates, so calls are cut by
        folding the weights (hgd.novice.folded.Folded, which also evaluates many rows
        bit for bit as it evaluates each one: `act_and_doubt_rows`).
        """
        m = self.members
        relu = self._config.activation == "relu"
        self._activate = (lambda h: np.maximum(h, 0.0, out=h)) if relu else (lambda h: np.tanh(h, out=h))

        w0 = self._weights[0]
        self._w0t = np.ascontiguousarray(w0.transpose(0, 2, 1).reshape(m * w0.shape[2], w0.shape[1]))
        self._b0_col = np.ascontiguousarray(self._biases[0].reshape(-1, 1))
        self._rest = [
            (np.ascontiguousarray(w.transpose(0, 2, 1)), np.ascontiguousarray(b[:, :, None]))
            for w, b in zip(self._weights[1:], self._biases[1:])
        ]
        self._inv_obs_std = input_scale(self._obs_std).astype(np.float32)
        self._act_std_col = self._act_std[:, None]
        self._act_mean_col = self._act_mean[:, None]
        # Variance scales with std^2 when de-normalising (the mean shift cancels).
        self._act_var_col = (self._act_std.astype(np.float64) ** 2).astype(np.float32)[:, None]

        self._folded = Folded(self._weights, self._biases, self._obs_mean, self._obs_std, self._act_mean,
                              self._act_std, self._activate)

    # ------------------------------------------------------------------ accessors

    @property
    def config(self) -> EnsembleConfig:
        return self._config

    @property
    def obs_dim(self) -> int:
        return self._obs_dim

    @property
    def act_dim(self) -> int:
        return self._act_dim

    @property
    def members(self) -> int:
        return self._members

    @property
    def weights(self) -> tuple[np.ndarray, ...]:
        """Read-only float32 weights, layer l of shape (M, in_l, out_l)."""
        return self._weights

    @property
    def biases(self) -> tuple[np.ndarray, ...]:
        """Read-only float32 biases, layer l of shape (M, out_l)."""
        return self._biases

    @property
    def normalisation(self) -> dict[str, np.ndarray]:
        """Read-only float32 obs_mean, obs_std, act_mean, act_std. The network sees
        (obs - obs_mean) / obs_std, with 0 for a feature at STD_FLOOR (config.input_scale),
        and its outputs are scaled by act_std, shifted by act_mean. obs_std is half the features'
        physical ranges for a novice fitted with obs_range (the protocol's), else their spread."""
        return {
            "obs_mean": self._obs_mean,
            "obs_std": self._obs_std,
            "act_mean": self._act_mean,
            "act_std": self._act_std,
        }

    def __repr__(self) -> str:
        return (
            f"Ensemble(members={self.members}, obs_dim={self.obs_dim}, act_dim={self.act_dim}, "
            f"hidden={self._config.hidden}, activation={self._config.activation!r})"
        )

    # ------------------------------------------------------------------ training

    @classmethod
    def fit(
        cls,
        observations: np.ndarray,
        actions: np.ndarray,
        config: EnsembleConfig,
        progress: Callable[[int, float], None] | None = None,
        *,
        obs_range: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[Ensemble, TrainingReport]:
        """Train an ensemble on rows (observations[i], actions[i]).

        observations: (N, obs_dim), actions: (N, act_dim), finite numbers; obs_dim and
        act_dim are taken from them. A random validation_fraction of the rows is held
        out (shared by all members); actions are normalised by the mean and std of the
        training rows. Observations are centred on the training rows' mean and, with
        `obs_range` = (low, high) per feature (its physical range: the protocol passes
        hgd.world.observation.feature_ranges), divided by half of high - low, so no feature's
        scale depends on how much it varied in the data, and a feature constant in the data
        reaches the network as exactly 0 (its first-layer weights get no gradient and keep their
        small initial values); without obs_range, by the training rows' std, and a feature whose
        std is at the STD_FLOOR (1e-3, in its own units) is not read (config.input_scale). Every member is initialised differently
        and, with config.bootstrap, trains on its own bootstrap resample; all are
        stepped together by Adam on the sum over members of each member's MSE in
        normalised action units. After each epoch `progress(epoch, mean validation
        MSE over members)` is called. Each member keeps its best-validation weights
        and stops after config.patience epochs without improving; training ends when
        all have stopped or after config.max_epochs.

        Deterministic: the same data, config and seed give bit-identical weights.
        Raises DataError (naming the array, and the first non-finite row, or obs_range) or
        ConfigError before any training.
        """
        from hgd.novice.training import fit_arrays  # torch is imported only to train

        weights, biases, normalisation, report = fit_arrays(observations, actions, config, progress, obs_range)
        return cls(weights, biases, config=config, **normalisation), report

    # ------------------------------------------------------------------ inference

    def _as_obs(self, obs: object) -> np.ndarray:
        try:
            return np.asarray(obs, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DataError(f"obs must be a numeric array: {exc}") from None

    def _batch(self, x: np.ndarray) -> np.ndarray:
        """Checked float32 (B, obs_dim) array from a 1-D or 2-D float64 one."""
        if x.ndim == 1 and x.shape[0] == self.obs_dim:
            x = x[None, :]
        elif x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise DataError(f"obs must have shape ({self.obs_dim},) or (batch, {self.obs_dim}), got {x.shape}")
        check_finite("obs", x)
        return x.astype(np.float32)

    def _forward(self, x: np.ndarray) -> np.ndarray:
        """(B, obs_dim) raw float32 observations -> (M, act_dim, B) normalised outputs."""
        z = x - self._obs_mean
        z *= self._inv_obs_std
        h = self._w0t @ z.T
        h += self._b0_col
        b = z.shape[0]
        for w, bias in self._rest:
            self._activate(h)
            h = w @ h.reshape(self._members, -1, b)
            h += bias
        return h.reshape(self._members, self._act_dim, b)

    def _evaluate(self, obs: object, want_doubt: bool) -> tuple[np.ndarray, np.ndarray | float | None]:
        x = self._as_obs(obs)
        if x.shape == (self._obs_dim,):
            return self._folded.one(x, want_doubt)
        x = self._batch(x)
        n = x.shape[0]
        actions = np.empty((n, self._act_dim), dtype=np.float64)
        doubts = np.empty(n, dtype=np.float64) if want_doubt else None
        m = self._members
        for lo in range(0, n, _CHUNK):
            hi = min(lo + _CHUNK, n)
            out = self._forward(x[lo:hi])  # (M, A, b), normalised
            mean = out.sum(axis=0)
            mean *= 1.0 / m
            if want_doubt:
                dev = out - mean
                dev *= dev
                var = dev.sum(axis=0)
                var *= self._act_var_col * (1.0 / (m - 1))
                var *= var
                doubts[lo:hi] = np.sqrt(var.sum(axis=0))
            mean *= self._act_std_col
            mean += self._act_mean_col
            actions[lo:hi] = mean.T
        for values in (actions, doubts):
            if values is not None and not np.isfinite(values).all():
                raise NonFiniteOutput(int(np.flatnonzero(~np.isfinite(values.reshape(n, -1)).all(axis=1))[0]))
        return actions, doubts

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Ensemble-mean action: (obs_dim,) -> (act_dim,), or (B, obs_dim) -> (B, act_dim)."""
        return self._evaluate(obs, want_doubt=False)[0]

    def doubt(self, obs: np.ndarray) -> np.ndarray | float:
        """Doubt d_N = L2 norm of the per-output unbiased (ddof=1) variances across
        members, in original action units: (obs_dim,) -> float, (B, obs_dim) -> (B,)."""
        return self._evaluate(obs, want_doubt=True)[1]

    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
        """`act(obs)` and `doubt(obs)` from one forward pass.

        One observation runs in float64, batches in float32 (in chunks of
        8192 rows); the two agree to float32 precision, not bit for bit.
        """
        return self._evaluate(obs, want_doubt=True)

    def act_and_doubt_rows(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, obs_dim) -> (actions (B, act_dim), doubts (B,)), float64: row i is bit for bit
        `act_and_doubt(obs[i])` (the one-observation float64 path, hgd.novice.folded), for
        drives stepped together; slower per row than the float32 batch path."""
        x = self._as_obs(obs)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise DataError(f"obs must have shape (batch, {self.obs_dim}), got {x.shape}")
        return self._folded.rows(x)

    def member_actions(self, obs: np.ndarray) -> np.ndarray:
        """Every member's action in original units (float32 arithmetic):
        (obs_dim,) -> (M, act_dim), (B, obs_dim) -> (M, B, act_dim)."""
        raw = self._as_obs(obs)
        x = self._batch(raw)
        n = x.shape[0]
        result = np.empty((self._members, n, self._act_dim), dtype=np.float64)
        for lo in range(0, n, _CHUNK):
            hi = min(lo + _CHUNK, n)
            out = self._forward(x[lo:hi])
            out *= self._act_std_col
            out += self._act_mean_col
            result[:, lo:hi] = out.transpose(0, 2, 1)
        return result[:, 0] if raw.ndim == 1 else result

    # ------------------------------------------------------------------ checkpoints

    def to_bytes(self) -> bytes:
        """A safetensors checkpoint (hgd.novice.checkpoint.encode): tensors layers.{l}.weight
        (M, in, out) and layers.{l}.bias (M, out), float32; metadata JSON with format version,
        a sha256 of the tensors, obs_dim, act_dim, the config and the normalisation."""
        return checkpoint.encode(self._weights, self._biases, self.normalisation, self._config,
                                 self.obs_dim, self.act_dim)

    @classmethod
    def from_bytes(cls, data: bytes, expected_obs_dim: int | None = None) -> Ensemble:
        """Load bytes written by `to_bytes`. Only JSON and raw float32 arrays are
        read, never code. Raises CheckpointError for corrupt or truncated bytes (the
        tensors are checked against their sha256), a different format version,
        missing or mis-shaped tensors, or an obs_dim other than expected_obs_dim."""
        saved = checkpoint.decode(data, expected_obs_dim)
        try:
            ensemble = cls(saved.weights, saved.biases, config=saved.config, **saved.normalisation)
        except (DataError, ConfigError) as exc:
            raise CheckpointError(f"checkpoint is inconsistent: {exc}") from None
        if (ensemble.obs_dim, ensemble.act_dim) != (saved.obs_dim, saved.act_dim):
            raise CheckpointError(
                f"checkpoint tensors give obs_dim={ensemble.obs_dim}, act_dim={ensemble.act_dim} "
                f"but metadata says {saved.obs_dim}, {saved.act_dim}"
            )
        return ensemble
