"""ThriftyDAgger's risk critic Q_R(o, a): twin critics learned by temporal-difference backups
(Hoque et al. 2021; reference code ryanhoque/thriftydagger, thrifty/algos/core.py: MLPQFunction,
Ensemble.safety; thriftydagger.py: QReplayBuffer, compute_loss_q, update_q).

Success, for this task: `horizon` steps pass with no collision or road departure (robot.success_horizon:
175 steps, 17.5 s, the reference's episode length MAX_EP_LEN, over which its success is judged). Our
roads take over 2,000 steps; with success only at the road's end, a handful of successes per 20,000
transitions left Q_R near its untrained 0.35 on the expert's own states (measured), far from the
scale of the reference's a priori thresholds 0.48 / 0.495. So each rollout is cut into
horizon-step segments and each recorded step (o_t, a_t, o_{t+1}) becomes one transition:
- a collision or a departure begins in the step, or the car ends it off the road: a failure,
  terminal, reward 0;
- else the step ends a segment (its (horizon)th step), the road (the env's end of road) or the
  episode's time: a success, terminal, reward 1;
- else the rollout's last step, cut by a label or step budget: left out (no next observation and no
  outcome; the reference leaves out its time boundaries in the same way);
- else reward 0, not terminal, next observation o_{t+1}.
The segment's end is not in the observation, so Q_R learns the discounted probability that no failure
comes before a horizon that ends each step with chance 1/horizon. a_t is the executed action.
Q_R(o, a) estimates that probability,
r + gamma (1 - done) min(Q1'(o', pi_N(o')), Q2'(o', pi_N(o'))) its TD target (td_target), the
primes the target critics, pi_N the novice's ensemble-mean action; safety(o, a) = min(Q1, Q2).

RiskCritic is the inference side in numpy (rollouts never import torch); its training is
hgd.algorithms.critic_training. A checkpoint (to_bytes) is an .npz read with allow_pickle=False and
a JSON header with a SHA-256 of every array: it loads without executing code.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from hgd.algorithms.records import Records
from hgd.errors import CheckpointError, DataError
from hgd.npz import pack, unpack

CRITIC_FORMAT = 1


class Transitions(NamedTuple):
    """Critic training data, one row per transition (float32)."""

    obs: np.ndarray  # (n, obs_dim)
    act: np.ndarray  # (n, act_dim)
    next_obs: np.ndarray  # (n, obs_dim); o_t itself where done (never read: (1 - done) = 0)
    reward: np.ndarray  # (n,) 1 for a success
    done: np.ndarray  # (n,) 1 for a terminal transition


def transitions(records: Records, horizon: int) -> Transitions:
    """Every recorded step of `records` as a transition by the success rule above (module docstring),
    each rollout cut into segments of `horizon` steps."""
    n = len(records)
    starts = records.rollout_starts()
    step = np.arange(n) - np.repeat(starts[:-1], np.diff(starts))  # the step's index within its rollout
    failure = records.collision_start | records.departure_start | records.off_road
    ends = records.terminated | records.truncated | ((step + 1) % horizon == 0)
    success = ends & ~failure
    done = failure | ends
    last = np.zeros(n, dtype=bool)
    last[starts[1:] - 1] = True  # the last step of each rollout
    keep = (done | ~last) & np.isfinite(records.obs).all(axis=1) & np.isfinite(records.executed_action).all(axis=1)
    following = np.minimum(np.arange(n) + 1, max(n - 1, 0))  # row t + 1 (a rollout's last row is done or left out)
    next_obs = np.where(done[:, None], records.obs, records.obs[following])
    return Transitions(records.obs[keep], records.executed_action[keep], next_obs[keep],
                       success[keep].astype(np.float32), done[keep].astype(np.float32))


def td_target(reward: Any, done: Any, q1_next: Any, q2_next: Any, gamma: float) -> Any:
    """The reference's Bellman backup r + gamma (1 - d) min(Q1'(o', a'), Q2'(o', a')), for numpy
    arrays or torch tensors alike."""
    smaller = q1_next.minimum(q2_next) if hasattr(q1_next, "minimum") else np.minimum(q1_next, q2_next)
    return reward + gamma * (1 - done) * smaller


def critic_inputs(obs: np.ndarray, act: np.ndarray) -> np.ndarray:
    """The critics' input rows (o, a), float64."""
    return np.concatenate([np.asarray(obs, np.float64).reshape(-1, np.shape(obs)[-1]),
                           np.asarray(act, np.float64).reshape(-1, np.shape(act)[-1])], axis=1)


class RiskCritic:
    """Two critics and their two target critics, each an MLP (o, a) -> sigmoid, tanh between layers.

    weights[l] (4, in, out) and biases[l] (4, out): rows 0, 1 the critics Q1, Q2 and 2, 3 their
    targets; inputs are centred by `mean` and multiplied by `scale` (0 for a feature that did not
    vary in the training data: hgd.novice.config.input_scale)."""

    def __init__(self, weights: list[np.ndarray], biases: list[np.ndarray], mean: np.ndarray, scale: np.ndarray,
                 report: dict | None = None) -> None:
        self.weights = [np.asarray(w, np.float32) for w in weights]
        self.biases = [np.asarray(b, np.float32) for b in biases]
        self.mean, self.scale = np.asarray(mean, np.float64), np.asarray(scale, np.float64)
        self.report = dict(report or {})
        self._check()
        # the per-step path: the two critics side by side as one float64 network (block-diagonal layers),
        # the normalisation folded into the first layer: one matrix-vector product per layer
        first = self.weights[0][:2].astype(np.float64) * self.scale[None, :, None]  # (2, in, out)
        self._w = [np.concatenate([first[0], first[1]], axis=1).T]
        self._b = [np.concatenate([self.biases[0][0], self.biases[0][1]]).astype(np.float64)
                   - self._w[0] @ self.mean]
        for w, b in zip(self.weights[1:], self.biases[1:]):
            block = np.zeros((2 * w.shape[2], 2 * w.shape[1]))
            block[:w.shape[2], :w.shape[1]], block[w.shape[2]:, w.shape[1]:] = w[0].T, w[1].T
            self._w.append(block)
            self._b.append(np.concatenate([b[0], b[1]]).astype(np.float64))
        self._input = np.empty(self.mean.shape[0])

    def _check(self) -> None:
        if not self.weights or len(self.weights) != len(self.biases):
            raise CheckpointError("critic: weights and biases must be non-empty lists of one length")
        width = self.mean.shape[0]
        if self.scale.shape != (width,):
            raise CheckpointError(f"critic: mean {self.mean.shape} and scale {self.scale.shape} differ")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 3 or w.shape[0] != 4 or w.shape[1] != width or b.shape != (4, w.shape[2]):
                raise CheckpointError(f"critic: layer {i} has weights {w.shape} and biases {b.shape}, expected "
                                      f"(4, {width}, out) and (4, out)")
            width = w.shape[2]
        if width != 1:
            raise CheckpointError(f"critic: the last layer has {width} outputs, expected 1")
        arrays = [*self.weights, *self.biases, self.mean, self.scale]
        if not all(np.isfinite(a).all() for a in arrays):
            raise CheckpointError("critic: a weight or the normalisation is not finite")

    @property
    def hidden(self) -> tuple[int, ...]:
        return tuple(int(w.shape[2]) for w in self.weights[:-1])

    def _forward(self, z: np.ndarray, weights: list[np.ndarray], biases: list[np.ndarray]) -> np.ndarray:
        """(B, in) normalised inputs -> (K, B) outputs of the K stacked critics."""
        h = np.broadcast_to(z, (weights[0].shape[0], *z.shape))
        last = len(weights) - 1
        for i, (w, b) in enumerate(zip(weights, biases)):
            h = h @ w + b
            if i < last:
                h = np.tanh(h)
        return 1.0 / (1.0 + np.exp(-h[..., 0]))

    def safety(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """min(Q1, Q2) at each row (o, a): the reference's Ensemble.safety (closer to 1 is safer)."""
        z = (critic_inputs(obs, act) - self.mean) * self.scale
        q = self._forward(z, [w[:2].astype(np.float64) for w in self.weights],
                          [b[:2, None, :].astype(np.float64) for b in self.biases])
        return q.min(axis=0)

    def safety_one(self, obs: np.ndarray, act: np.ndarray) -> float:
        """safety of one (o, a), the per-step path (NaN where o or a is not finite); agrees with safety()
        to float64 rounding."""
        x = self._input
        k = len(obs)
        x[:k], x[k:] = obs, act
        if not np.isfinite(x).all():
            return math.nan
        h = x
        last = len(self._w) - 1
        for i, (w, b) in enumerate(zip(self._w, self._b)):
            h = w @ h + b
            if i < last:
                np.tanh(h, out=h)
        return 1.0 / (1.0 + math.exp(-min(h[0], h[1])))  # the sigmoid is increasing: min before it

    # -- checkpoint ------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        arrays = {**{f"weight_{i}": w for i, w in enumerate(self.weights)},
                  **{f"bias_{i}": b for i, b in enumerate(self.biases)}, "mean": self.mean, "scale": self.scale}
        return pack({"format": CRITIC_FORMAT, "layers": len(self.weights), "report": self.report}, arrays, sort_keys=True)

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "critic") -> RiskCritic:
        """A checkpoint written by to_bytes; CheckpointError naming `source` for anything else."""
        header, arrays = unpack(data, source, "hgd critic checkpoint", CheckpointError)
        if header.get("format") != CRITIC_FORMAT:
            raise CheckpointError(f"{source}: critic format {header.get('format')!r}, this hgd reads {CRITIC_FORMAT}")
        layers = header.get("layers")
        names = {*(f"{p}_{i}" for p in ("weight", "bias") for i in range(layers if isinstance(layers, int) else 0)),
                 "mean", "scale"}
        if set(arrays) != names:
            raise CheckpointError(f"{source}: critic arrays {sorted(arrays)} do not match its header")
        report = header.get("report") if isinstance(header.get("report"), dict) else {}
        try:
            return cls([arrays[f"weight_{i}"] for i in range(layers)], [arrays[f"bias_{i}"] for i in range(layers)],
                       arrays["mean"], arrays["scale"], report)
        except CheckpointError as exc:
            raise CheckpointError(f"{source}: {exc}") from None


def check_transitions(data: Transitions) -> None:
    """Training data a critic can learn from: at least one transition, finite inputs."""
    if data.obs.shape[0] == 0:
        raise DataError("critic: no transition to train on")
    if not (np.isfinite(data.next_obs).all() and np.isfinite(data.obs).all()):
        raise DataError("critic: a transition has a non-finite observation")
