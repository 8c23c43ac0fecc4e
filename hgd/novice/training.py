"""Training of the stacked-weight ensemble (torch). Imported by Ensemble.fit only, so
that inference -- rollouts, evaluation -- never pays torch's import time. fit_arrays
returns the trained arrays; Ensemble.fit builds the Ensemble from them."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import torch

from hgd.errors import ConfigError, DataError
from hgd.novice.config import EnsembleConfig, TrainingReport, as_2d_float, input_scale, normaliser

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
    if previous != n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if previous != n:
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
    n_val = round(config.validation_fraction * n)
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
) -> tuple[list[np.ndarray], list[np.ndarray], dict[str, np.ndarray], TrainingReport]:
    """Ensemble.fit's training (see its docstring): (weights, biases, normalisation, report),
    the arrays in the shapes and with the keys of the Ensemble constructor's arguments."""
    start = time.perf_counter()
    obs, act, n_val = _checked_training_data(observations, actions, config, progress)
    n = obs.shape[0]
    n_train = n - n_val

    # One seed sequence feeds both generators, so nothing depends on global RNG state.
    numpy_seq, torch_seq = np.random.SeedSequence(config.seed).spawn(2)
    rng = np.random.default_rng(numpy_seq)
    generator = torch.Generator().manual_seed(int(torch_seq.generate_state(1, np.uint64)[0] >> 1))

    perm = rng.permutation(n)
    val_rows, train_rows = perm[:n_val], perm[n_val:]
    # Normalisers come from the training split only, so validation stays held out.
    obs_mean, obs_std = normaliser("observations", obs[train_rows])
    act_mean, act_std = normaliser("actions", act[train_rows])

    def normalised(a: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(((a - mean) * scale).astype(np.float32))

    obs_scale, act_scale = input_scale(obs_std), 1.0 / act_std.astype(np.float64)
    x_train = normalised(obs[train_rows], obs_mean, obs_scale)
    y_train = normalised(act[train_rows], act_mean, act_scale)
    x_val = normalised(obs[val_rows], obs_mean, obs_scale)
    y_val = normalised(act[val_rows], act_mean, act_scale)

    m = config.members
    if config.bootstrap:
        member_rows = rng.integers(0, n_train, size=(m, n_train))
    else:
        member_rows = np.broadcast_to(np.arange(n_train), (m, n_train))

    with _torch_threads(_TRAIN_THREADS):
        sizes = (obs.shape[1], *config.hidden, act.shape[1])
        layers = _init_layers(sizes, m, generator)
        params = [p for layer in layers for p in layer]
        # fused: one kernel per step instead of ~10 small ops per tensor (~15% faster here).
        optimiser = torch.optim.Adam(params, lr=config.learning_rate, weight_decay=config.weight_decay, fused=True)
        best_params = [p.detach().clone() for p in params]
        best_val = np.full(m, np.inf)
        best_epoch = np.zeros(m, dtype=np.int64)
        train_at_best = np.full(m, np.nan)
        since_best = np.zeros(m, dtype=np.int64)
        active = np.ones(m, dtype=bool)
        history: list[float] = []
        epoch = 0
        for epoch in range(1, config.max_epochs + 1):
            # Each member walks its own resample in its own order.
            order = torch.from_numpy(rng.permuted(member_rows, axis=1))
            train_loss = _train_epoch(layers, optimiser, x_train, y_train, order, config)
            with torch.no_grad():
                val_loss = _validation_loss(layers, x_val, y_val, config.activation)
                improved = active & (val_loss < best_val)
                if improved.any():
                    mask = torch.from_numpy(improved)
                    for p, best in zip(params, best_params):
                        best[mask] = p.detach()[mask]
            best_val[improved] = val_loss[improved]
            best_epoch[improved] = epoch
            train_at_best[improved] = train_loss[improved]
            since_best[improved] = 0
            since_best[active & ~improved] += 1
            # A member out of patience keeps stepping with the rest (cheaper than
            # splitting the stacked weights), but its kept weights no longer change.
            active &= since_best < config.patience

            history.append(float(val_loss.mean()))
            if progress is not None:
                progress(epoch, history[-1])
            if not active.any():
                break

    weights = [best_params[2 * i].numpy() for i in range(len(layers))]
    biases = [best_params[2 * i + 1].numpy()[:, 0, :] for i in range(len(layers))]
    normalisation = {"obs_mean": obs_mean, "obs_std": obs_std, "act_mean": act_mean, "act_std": act_std}
    report = TrainingReport(
        epochs_run=epoch,
        stopped_early=not active.any() and epoch < config.max_epochs,
        best_epoch=tuple(int(e) for e in best_epoch),
        best_val_loss=tuple(float(v) for v in best_val),
        train_loss=tuple(float(v) for v in train_at_best),
        wall_time_s=time.perf_counter() - start,
        n_train=n_train,
        n_val=n_val,
        val_loss_history=tuple(history),
    )
    return weights, biases, normalisation, report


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
    for lo in range(0, n_train, config.batch_size):
        rows = order[:, lo : lo + config.batch_size]  # (M, b): member m's minibatch is x[rows[m]]
        pred = _torch_forward(layers, x[rows], config.activation)
        per_member = (pred - y[rows]).square().mean(dim=(1, 2))
        optimiser.zero_grad(set_to_none=True)
        # Members share no parameters, so the sum gives each its own MSE gradient.
        per_member.sum().backward()
        optimiser.step()
        epoch_loss += per_member.detach().double() * rows.shape[1]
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


