"""Training of ThriftyDAgger's twin risk critics by TD backups, on the reference's schedule
(ryanhoque/thriftydagger, thrifty/algos/thriftydagger.py: compute_loss_q 243-258, update_q 268-279,
the retraining 469-481), epoch by epoch: fresh critics and a fresh Adam (lr 1e-3, torch's defaults
otherwise), the target critics carried over from the previous epoch (the reference re-creates its
actor-critic every iteration but not ac_targ; the first epoch's targets are a copy of its fresh
critics); critic_steps = 12,500 steps, each a batch of critic_batch = 50 transitions of which
min(#successes, int(50 * 0.1)) are successes (sample_batch's pos_fraction, each part drawn without
replacement), loss (Q1 - y)^2 + (Q2 - y)^2 averaged over the batch with y the TD target at the
target critics, and after every second step (the reference's `timer % 2 == 0`, from the first) the
targets move toward the critics by Polyak averaging with 0.995.

The critics are small (two MLPs of (32, 32) units) and the batches 50 rows, so a step is a few dozen
tiny array operations: written out in numpy (forward, backward, Adam on one flat parameter vector),
a step costs about a tenth of what torch's autograd and optimiser overheads cost at this size, which
is what lets the reference's 12,500 steps fit in the novice's training time (benchmarks/bench_critic.py).
tests/test_thrifty.py checks the gradients and the Adam step against torch's.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hgd.algorithms.critic import RiskCritic, Transitions, check_transitions, critic_inputs, td_target
from hgd.algorithms.robot import RobotGateConfig
from hgd.errors import DataError
from hgd.novice.config import input_scale, normaliser
from hgd.novice.split import split_rng

ACTIVATION = "tanh"  # the novice's (the reference's critics share its policy's activation)
BETAS, EPS = (0.9, 0.999), 1e-8  # torch.optim.Adam's defaults, which the reference keeps


class Params:
    """Every layer's weights (K, in, out) and biases (K, 1, out) of K stacked MLPs as views into one
    flat float32 vector (so Adam and Polyak averaging are a few whole-vector operations)."""

    def __init__(self, shapes: list[tuple[int, ...]], flat: np.ndarray) -> None:
        self.shapes, self.flat, self.views, offset = shapes, flat, [], 0
        for shape in shapes:
            size = math.prod(shape)
            self.views.append(flat[offset:offset + size].reshape(shape))
            offset += size
        if offset != flat.size:
            raise ValueError(f"a parameter vector of {flat.size} values for shapes of {offset}")
        self.layers: list[tuple[np.ndarray, np.ndarray]] = list(zip(self.views[0::2], self.views[1::2]))

    @classmethod
    def zeros(cls, sizes: tuple[int, ...], members: int) -> Params:
        shapes = [s for a, b in zip(sizes[:-1], sizes[1:]) for s in ((members, a, b), (members, 1, b))]
        return cls(shapes, np.zeros(sum(math.prod(s) for s in shapes), np.float32))

    def like(self) -> Params:
        """Zeros of the same layout."""
        return Params(self.shapes, np.zeros_like(self.flat))

    def copy(self) -> Params:
        return Params(self.shapes, self.flat.copy())


def init_params(sizes: tuple[int, ...], members: int, rng: np.random.Generator) -> Params:
    """torch.nn.Linear's default initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and
    biases, drawn independently for every member."""
    params = Params.zeros(sizes, members)
    for (w, b), fan_in in zip(params.layers, sizes[:-1]):
        bound = 1.0 / math.sqrt(fan_in)
        w[...] = rng.uniform(-bound, bound, w.shape)
        b[...] = rng.uniform(-bound, bound, b.shape)
    return params


def forward(params: Params, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """(B, in) inputs -> (K, B) sigmoid outputs of the K stacked critics, and every layer's input (for
    backward): tanh between layers."""
    hidden, h = [x], x
    layers = params.layers
    for i, (w, b) in enumerate(layers):
        z = np.matmul(h, w)
        z += b
        h = np.tanh(z) if i < len(layers) - 1 else z
        hidden.append(h)
    out = h[..., 0]
    return 0.5 + 0.5 * np.tanh(0.5 * out), hidden  # the sigmoid, without exp's overflow


def loss_and_gradient(params: Params, grad: Params, x: np.ndarray, target: np.ndarray) -> float:
    """sum_k mean_b (Q_k(x_b) - target_b)^2, its gradient written into `grad`."""
    q, hidden = forward(params, x)
    diff = q - target
    loss = float(np.einsum("kb,kb->", diff, diff)) / x.shape[0]
    delta = (2.0 / x.shape[0] * diff * q * (1.0 - q))[..., None]  # d loss / d pre-sigmoid output, (K, B, 1)
    layers, grads = params.layers, grad.layers
    for i in range(len(layers) - 1, -1, -1):
        h_in = hidden[i]
        gw, gb = grads[i]
        np.matmul(h_in.T if h_in.ndim == 2 else h_in.transpose(0, 2, 1), delta, out=gw)
        gb[...] = delta.sum(axis=1, keepdims=True)
        if i:
            delta = np.matmul(delta, layers[i][0].transpose(0, 2, 1))
            delta *= 1.0 - h_in * h_in
    return loss


class Adam:
    """torch.optim.Adam's update (no weight decay, no amsgrad) on a flat float32 vector."""

    def __init__(self, size: int, lr: float) -> None:
        self.lr, self.t = lr, 0
        self.m, self.v = np.zeros(size, np.float32), np.zeros(size, np.float32)

    def step(self, params: np.ndarray, grad: np.ndarray) -> None:
        (b1, b2), self.t = BETAS, self.t + 1
        self.m *= b1
        self.m += (1 - b1) * grad
        self.v *= b2
        self.v += (1 - b2) * grad * grad
        denom = np.sqrt(self.v) / math.sqrt(1 - b2 ** self.t)
        denom += EPS
        params -= (self.lr / (1 - b1 ** self.t)) * self.m / denom


def distinct_draws(rng: np.random.Generator, pool: np.ndarray, steps: int, k: int) -> np.ndarray:
    """(steps, k) members of `pool`, each row k distinct members (uniform over the k-subsets; with
    replacement where the pool has fewer than k): rows drawn with replacement, those with a repeat
    drawn again until none has."""
    if k == 0 or pool.size == 0:
        return np.empty((steps, 0), np.int64)
    if pool.size < k:
        return pool[rng.integers(0, pool.size, (steps, k))]
    if pool.size < 4 * k:  # dense: a shuffle per row
        return np.stack([rng.choice(pool, k, replace=False) for _ in range(steps)])
    idx = rng.integers(0, pool.size, (steps, k))
    while True:
        ordered = np.sort(idx, axis=1)
        again = np.flatnonzero((ordered[:, 1:] == ordered[:, :-1]).any(axis=1))
        if again.size == 0:
            return pool[idx]
        idx[again] = rng.integers(0, pool.size, (again.size, k))


def batches(rng: np.random.Generator, positives: np.ndarray, negatives: np.ndarray, steps: int, size: int,
            fraction: float) -> np.ndarray:
    """Every step's batch rows (steps, size): the reference's sample_batch(pos_fraction), min(#successes,
    int(size * fraction)) rows from the successful transitions and the rest from the others."""
    k = min(positives.size, int(size * fraction))
    return np.concatenate([distinct_draws(rng, positives, steps, k),
                           distinct_draws(rng, negatives, steps, size - k)], axis=1)


def train_critic(data: Transitions, next_actions: np.ndarray, config: RobotGateConfig, seed: int,
                 previous: RiskCritic | None = None) -> tuple[RiskCritic, float]:
    """(the critic, its training's wall time in s): Q_R on `data`, the TD targets evaluating the novice's
    actions `next_actions` at the next observations (pi_N(o'), fixed during training); `previous`, the
    last epoch's critic, gives the target critics (None: copies of the fresh critics). Deterministic in
    `seed`."""
    start = time.perf_counter()
    check_transitions(data)
    if next_actions.shape != data.act.shape or not np.isfinite(next_actions).all():
        raise DataError(f"critic: next actions {next_actions.shape} must be finite and match the actions {data.act.shape}")
    inputs = critic_inputs(data.obs, data.act)
    mean, std = normaliser("critic inputs", inputs)
    scale = input_scale(std)
    x = ((inputs - mean) * scale).astype(np.float32)
    x_next = ((critic_inputs(data.next_obs, next_actions) - mean) * scale).astype(np.float32)
    reward, done = data.reward.astype(np.float32), data.done.astype(np.float32)
    positives, negatives = np.flatnonzero(data.reward > 0), np.flatnonzero(data.reward == 0)
    rng, init_seed = split_rng(seed)
    sizes = (inputs.shape[1], *config.critic_hidden, 1)
    params = init_params(sizes, 2, np.random.default_rng(init_seed))
    if previous is None or previous.hidden != config.critic_hidden or previous.mean.shape != mean.shape:
        target = params.copy()
    else:
        target = Params.zeros(sizes, 2)
        for (tw, tb), w, b in zip(target.layers, previous.weights, previous.biases):
            tw[...], tb[...] = w[2:], b[2:, None, :]
    grad, adam = params.like(), Adam(params.flat.size, config.critic_learning_rate)
    rows = batches(rng, positives, negatives, config.critic_steps, config.critic_batch,
                   config.critic_positive_fraction)
    keep, polyak = np.float32(config.critic_polyak), np.float32(1 - config.critic_polyak)
    losses: list[float] = []
    updates = 0
    for step in range(config.critic_steps):
        batch = rows[step]
        q_next, _ = forward(target, x_next[batch])
        backup = td_target(reward[batch], done[batch], q_next[0], q_next[1], config.gamma).astype(np.float32)
        loss = loss_and_gradient(params, grad, x[batch], backup)
        adam.step(params.flat, grad.flat)
        if step % 2 == 0:  # the reference's `timer % 2 == 0`
            target.flat *= keep
            target.flat += polyak * params.flat
            updates += 1
        if step >= config.critic_steps - 100:
            losses.append(loss)
    weights = [np.concatenate([w, tw]) for (w, _), (tw, _) in zip(params.layers, target.layers)]
    biases = [np.concatenate([b[:, 0, :], tb[:, 0, :]]) for (_, b), (_, tb) in zip(params.layers, target.layers)]
    report = {"transitions": int(len(data.obs)), "successes": int(positives.size),
              "terminal_failures": int(((data.done > 0) & (data.reward == 0)).sum()), "steps": int(config.critic_steps),
              "polyak_updates": updates, "final_loss": float(np.mean(losses)) if losses else None}
    return RiskCritic(weights, biases, mean, scale, report), time.perf_counter() - start
