"""Training of ThriftyDAgger's twin risk critics by TD backups (torch; imported only to train, so
rollouts never pay torch's import time). As the reference's compute_loss_q / update_q, epoch by
epoch: fresh critics and a fresh Adam, the target critics carried over from the previous epoch
(the reference re-creates its actor-critic every iteration but not ac_targ; the first epoch's
targets are a copy of its fresh critics); each step a batch with a share of successful
transitions (pos_fraction), loss (Q1 - y)^2 + (Q2 - y)^2 averaged over the batch with y the TD
target, and every second step the targets move toward the critics by Polyak averaging."""

from __future__ import annotations

import time

import numpy as np
import torch

from hgd.algorithms.critic import RiskCritic, Transitions, check_transitions, critic_inputs, td_target
from hgd.algorithms.robot import RobotGateConfig
from hgd.errors import DataError
from hgd.novice.config import input_scale, normaliser
from hgd.novice.split import split_rng
from hgd.novice.training import _init_layers, _torch_forward, _torch_threads

ACTIVATION = "tanh"  # the novice's (the reference's critics share its policy's activation)


def _q(layers: list[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor) -> torch.Tensor:
    """(K, B, in) -> (K, B): each stacked critic's sigmoid output."""
    return torch.sigmoid(_torch_forward(layers, x, ACTIVATION)[..., 0])


def _batch(rng: np.random.Generator, positives: np.ndarray, negatives: np.ndarray, size: int,
           fraction: float) -> np.ndarray:
    """The reference's sample_batch(pos_fraction): min(#successes, size * fraction) rows drawn from the
    successful transitions and the rest from the others, each without replacement (with, where fewer
    rows than wanted exist), shuffled together."""
    k = min(positives.size, int(size * fraction))
    pos = rng.choice(positives, k, replace=False) if k else positives[:0]
    neg = rng.choice(negatives, size - k, replace=negatives.size < size - k) if size > k else negatives[:0]
    rows = np.concatenate([pos, neg])
    rng.shuffle(rows)
    return rows


def train_critic(data: Transitions, next_actions: np.ndarray, config: RobotGateConfig, seed: int,
                 previous: RiskCritic | None = None) -> tuple[RiskCritic, float]:
    """(the critic, its training's wall time in s): Q_R on `data`, the TD targets evaluating the novice's
    actions `next_actions` at the next observations (pi_N(o'), fixed during training); `previous`, the last epoch's critic, gives the
    target critics (None: copies of the fresh critics). Deterministic in `seed`."""
    start = time.perf_counter()
    check_transitions(data)
    if next_actions.shape != data.act.shape or not np.isfinite(next_actions).all():
        raise DataError(f"critic: next actions {next_actions.shape} must be finite and match the actions {data.act.shape}")
    inputs = critic_inputs(data.obs, data.act)
    mean, std = normaliser("critic inputs", inputs)
    scale = input_scale(std)

    def normalised(x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(((x - mean) * scale).astype(np.float32))

    x, x_next = normalised(inputs), normalised(critic_inputs(data.next_obs, next_actions))
    reward, done = torch.from_numpy(data.reward.astype(np.float32)), torch.from_numpy(data.done.astype(np.float32))
    positives, negatives = np.flatnonzero(data.reward > 0), np.flatnonzero(data.reward == 0)
    rng, torch_seed = split_rng(seed)
    generator = torch.Generator().manual_seed(torch_seed)
    sizes = (inputs.shape[1], *config.critic_hidden, 1)
    losses: list[float] = []
    with _torch_threads(1):
        layers = _init_layers(sizes, 2, generator)
        if previous is None or previous.hidden != config.critic_hidden or previous.mean.shape != mean.shape:
            target = [(w.detach().clone(), b.detach().clone()) for w, b in layers]
        else:
            target = [(torch.from_numpy(w[2:].copy()), torch.from_numpy(b[2:, None, :].copy()))
                      for w, b in zip(previous.weights, previous.biases)]
        params = [p for layer in layers for p in layer]
        optimiser = torch.optim.Adam(params, lr=config.critic_learning_rate, fused=True)
        for step in range(config.critic_steps):
            rows = torch.from_numpy(_batch(rng, positives, negatives, config.critic_batch,
                                           config.critic_positive_fraction))
            with torch.no_grad():
                q_next = _q(target, x_next[rows].expand(2, -1, -1))
                backup = td_target(reward[rows], done[rows], q_next[0], q_next[1], config.gamma)
            q = _q(layers, x[rows].expand(2, -1, -1))
            loss = (q - backup).square().mean(dim=1).sum()
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            if step % 2 == 0:  # the reference's `timer % 2 == 0`
                with torch.no_grad():
                    for (w, b), (tw, tb) in zip(layers, target):
                        tw.mul_(config.critic_polyak).add_((1 - config.critic_polyak) * w)
                        tb.mul_(config.critic_polyak).add_((1 - config.critic_polyak) * b)
            if step >= config.critic_steps - 100:
                losses.append(float(loss.detach()))
    weights = [np.concatenate([w.detach().numpy(), tw.numpy()]) for (w, _), (tw, _) in zip(layers, target)]
    biases = [np.concatenate([b.detach().numpy()[:, 0, :], tb.numpy()[:, 0, :]]) for (_, b), (_, tb) in zip(layers, target)]
    report = {"transitions": int(len(data.obs)), "successes": int(positives.size),
              "terminal_failures": int(((data.done > 0) & (data.reward == 0)).sum()), "steps": int(config.critic_steps),
              "final_loss": float(np.mean(losses)) if losses else None}
    return RiskCritic(weights, biases, mean, scale, report), time.perf_counter() - start
