"""Training of the stacked-weight ensemble (torch). Imported by Ensemble.fit only, so
that inference -- rollouts, evaluation -- never pays torch's import time. fit_arrays
returns the trained arrays; Ensemble.fit builds the Ensemble from them."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import torch

from hgd.errors import ConfigError, DataError
from hgd.novice.config import (
    EnsembleConfig,
    TrainingReport,
    as_2d_float,
    input_scale,
    normaliser,
    range_scale,
)
from hgd.novice.split import split_rng, split_rows, validation_count

# Rows per validation chunk during training, to bound memory on large datasets.
_VAL_CHUNK = 65536
# Torch threads during training: with matrices this small a second thread gains
# only ~20%, and when the cores are busy with other work OpenMP's waiting made a
# two-thread fit 10-40x slower (measured); one thread also keeps the arithmetic
# independent of the machine's core count.
_TRAIN_THREADS = 1


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """Temporarily set torch's intra-op thread count, restoring it afterwards."""
    previous = torch.get_num_threads()
    # always set, even when the count reads as n already: torch keeps its own count apart from
    # OpenMP's, so after threadpoolctl lowered OpenMP's (pipeline.runner) get_num_threads read 1
    # while torch still ran 2 threads -- two such forked workers on two cores fit 20x slower
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _init_layers(
    sizes: Sequence[int], members: int, generator: torch.Generator
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """torch.nn.Linear's default initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in))
    for weights and biases, drawn independently for every member."""
    layers = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / math.sqrt(fan_in)
        w = (torch.rand(members, fan_in, fan_out, generator=generator, dtype=torch.float32) * 2 - 1) * bound
        b = (torch.rand(members, 1, fan_out, generator=generator, dtype=torch.float32) * 2 - 1) * bound
        layers.append((w.requires_grad_(), b.requires_grad_()))
    return layers


def _torch_forward(
    layers: Sequence[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor, activation: str
) -> torch.Tensor:
    """(M, B, in) normalised inputs -> (M, B, out) normalised outputs, all members at once."""
    act = torch.tanh if activation == "tanh" else torch.relu
    h = x
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        h = torch.baddbmm(b, h, w)
        if i < last:
            h = act(h)
    return h


def _checked_training_data(
    observations: object, actions: object, config: object, progress: object
) -> tuple[np.ndarray, np.ndarray, int]:
    """Validated float64 observations and actions, and the validation row count."""
    if not isinstance(config, EnsembleConfig):
        raise ConfigError(f"config must be an EnsembleConfig, got {type(config).__name__}")
    if progress is not None and not callable(progress):
        raise ConfigError(f"progress must be callable or None, got {progress!r}")
    obs = as_2d_float("observations", observations)
    act = as_2d_float("actions", actions)
    n = obs.shape[0]
    if act.shape[0] != n:
        raise DataError(f"observations has {n} rows but actions has {act.shape[0]}; they must match")
    n_val = validation_count(n, config.validation_fraction)
    if n_val < 1 or n - n_val < 2:
        raise DataError(
            f"{n} rows are too few: validation_fraction={config.validation_fraction} leaves "
            f"{n_val} validation and {n - n_val} training rows (need >= 1 and >= 2)"
        )
    return obs, act, n_val


def fit_arrays(
    observations: object,
    actions: object,
    config: EnsembleConfig,
    progress: Callable[[int, float], None] | None,
    obs_range: object = None,
) -> tuple[list[np.ndarray], list[np.ndarray], dict[str, np.ndarray], TrainingReport]:
    """Ensemble.fit's training (see its docstring): (weights, biases, normalisation, report),
    the arrays in the shapes and with the keys of the Ensemble constructor's arguments."""
    start = time.perf_counter()
    obs, act, n_val = _checked_training_data(observations, actions, config, progress)
    obs_scale = None if obs_range is None else range_scale(obs_range, obs.shape[1])
    rng, torch_seed = split_rng(config.seed)
    generator = torch.Generator().manual_seed(torch_seed)
    data = _Split(obs, act, n_val, rng, obs_scale)
    if config.bootstrap:
        member_rows = rng.integers(0, data.n_train, size=(config.members, data.n_train))
    else:
        member_rows = np.broadcast_to(np.arange(data.n_train), (config.members, data.n_train))
    with _torch_threads(_TRAIN_THREADS):
        sizes = (obs.shape[1], *config.hidden, act.shape[1])
        layers = _init_layers(sizes, config.members, generator)
        fit = _early_stopped_fit(layers, data, member_rows, rng, config, progress)
    weights = [fit.best_params[2 * i].numpy() for i in range(len(layers))]
    biases = [fit.best_params[2 * i + 1].numpy()[:, 0, :] for i in range(len(layers))]
    report = TrainingReport(
        epochs_run=fit.epoch,
        stopped_early=not fit.active.any() and fit.epoch < config.max_epochs,
        best_epoch=tuple(int(e) for e in fit.best_epoch),
        best_val_loss=tuple(float(v) for v in fit.best_val),
        train_loss=tuple(float(v) for v in fit.train_at_best),
        wall_time_s=time.perf_counter() - start,
        n_train=data.n_train,
        n_val=n_val,
        val_loss_history=tuple(fit.history),
    )
    return weights, biases, data.normalisation, report


class _Split:
    """The training and validation rows, normalised by the training split's statistics only (so
    validation stays held out), as float32 tensors; the observations' scale is `obs_scale` (their
    physical half ranges) where given, else their spread on the training split."""

    def __init__(self, obs: np.ndarray, act: np.ndarray, n_val: int, rng: np.random.Generator,
                 obs_scale: np.ndarray | None = None) -> None:
        val_rows, train_rows = split_rows(rng, obs.shape[0], n_val)
        obs_mean, obs_std = normaliser("observations", obs[train_rows])
        if obs_scale is not None:
            obs_std = obs_scale
        act_mean, act_std = normaliser("actions", act[train_rows])
        obs_scale, act_scale = input_scale(obs_std), 1.0 / act_std.astype(np.float64)

        def normalised(a: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(((a - mean) * scale).astype(np.float32))

        self.n_train = len(train_rows)
        self.x_train = normalised(obs[train_rows], obs_mean, obs_scale)
        self.y_train = normalised(act[train_rows], act_mean, act_scale)
        self.x_val = normalised(obs[val_rows], obs_mean, obs_scale)
        self.y_val = normalised(act[val_rows], act_mean, act_scale)
        self.normalisation = {"obs_mean": obs_mean, "obs_std": obs_std, "act_mean": act_mean, "act_std": act_std}


@dataclass
class _Fit:
    """What the early-stopped fit keeps: each member's best weights and when and how well it got them."""

    best_params: list[torch.Tensor]
    best_val: np.ndarray
    best_epoch: np.ndarray
    train_at_best: np.ndarray
    active: np.ndarray
    history: list[float] = field(default_factory=list)
    epoch: int = 0


def _early_stopped_fit(layers: list[tuple[torch.Tensor, torch.Tensor]], data: _Split, member_rows: np.ndarray,
                       rng: np.random.Generator, config: EnsembleConfig,
                       progress: Callable[[int, float], None] | None) -> _Fit:
    """Adam over minibatches, every member in the same step, each keeping its weights of its best
    validation loss and stopping after `patience` epochs without improvement."""
    m = config.members
    params = [p for layer in layers for p in layer]
    # fused: one kernel per step instead of ~10 small ops per tensor (~15% faster here).
    optimiser = torch.optim.Adam(params, lr=config.learning_rate, weight_decay=config.weight_decay, fused=True)
    fit = _Fit([p.detach().clone() for p in params], np.full(m, np.inf), np.zeros(m, dtype=np.int64),
               np.full(m, np.nan), np.ones(m, dtype=bool))
    since_best = np.zeros(m, dtype=np.int64)
    for epoch in range(1, config.max_epochs + 1):
        fit.epoch = epoch
        # Each member walks its own resample in its own order.
        order = torch.from_numpy(rng.permuted(member_rows, axis=1))
        train_loss = _train_epoch(layers, optimiser, data.x_train, data.y_train, order, config)
        with torch.no_grad():
            val_loss = _validation_loss(layers, data.x_val, data.y_val, config.activation)
            improved = fit.active & (val_loss < fit.best_val)
            if improved.any():
                mask = torch.from_numpy(improved)
                for p, best in zip(params, fit.best_params):
                    best[mask] = p.detach()[mask]
        fit.best_val[improved] = val_loss[improved]
        fit.best_epoch[improved] = epoch
        fit.train_at_best[improved] = train_loss[improved]
        since_best[improved] = 0
        since_best[fit.active & ~improved] += 1
        # A member out of patience keeps stepping with the rest (cheaper than
        # splitting the stacked weights), but its kept weights no longer change.
        fit.active &= since_best < config.patience
        fit.history.append(float(val_loss.mean()))
        if progress is not None:
            progress(epoch, fit.history[-1])
        if not fit.active.any():
            break
    return fit


def _train_epoch(
    layers: Sequence[tuple[torch.Tensor, torch.Tensor]],
    optimiser: torch.optim.Optimizer,
    x: torch.Tensor,
    y: torch.Tensor,
    order: torch.Tensor,
    config: EnsembleConfig,
) -> np.ndarray:
    """One pass over the (M, n_train) row order; returns each member's mean minibatch MSE."""
    m, n_train = order.shape
    epoch_loss = torch.zeros(m, dtype=torch.float64)
    # every member's rows in its order, gathered once per epoch (one gather, not one per minibatch)
    xs, ys = x[order], y[order]
    for lo in range(0, n_train, config.batch_size):
        hi = min(lo + config.batch_size, n_train)  # member m's minibatch is x[order[m, lo:hi]]
        pred = _torch_forward(layers, xs[:, lo:hi], config.activation)
        per_member = (pred - ys[:, lo:hi]).square().mean(dim=(1, 2))
        optimiser.zero_grad(set_to_none=True)
        # Members share no parameters, so the sum gives each its own MSE gradient.
        per_member.sum().backward()
        optimiser.step()
        epoch_loss += per_member.detach().double() * (hi - lo)
    return (epoch_loss / n_train).numpy()


def _validation_loss(
    layers: Sequence[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor, y: torch.Tensor, activation: str
) -> np.ndarray:
    """Each member's MSE over the shared validation rows (all outputs), in chunks."""
    m = layers[0][0].shape[0]
    sq_err = torch.zeros(m, dtype=torch.float64)
    for lo in range(0, x.shape[0], _VAL_CHUNK):
        pred = _torch_forward(layers, x[lo : lo + _VAL_CHUNK].expand(m, -1, -1), activation)
        sq_err += (pred - y[lo : lo + _VAL_CHUNK]).square().sum(dim=(1, 2)).double()
    return (sq_err / y.numel()).numpy()


