"""Where the novice's training time goes, and its floor in the main job.

    python benchmarks/bench_training.py [--repeats N]

1. One Adam step of the stacked ensemble (hgd.novice.training's forward, backward and step on a
   512-row minibatch, one torch thread) for M = 5, 10, 25, 50 stacked members: if the cost per member
   falls with M, fitting a stage's seeds as one batched model would pay; if it is flat, it would not.
2. fit_arrays with the default EnsembleConfig on 10,000 and 20,000 rows (D_BC, and D after five
   epochs of 2,000 labels): the median wall of N fits.
3. The main job's training floor at this rule: 1 + 5 x 5 fits per seed (N_1, then every method's
   N_2..N_6) on 10,000 + 2,000 i rows, max_epochs each, times protocol.seeds, at the measured cost
   per row-epoch, over the machine's cores (seeds run one per core): an upper bound where members
   stop early.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch

from hgd.novice import EnsembleConfig
from hgd.novice.training import fit_arrays
from hgd.protocol import ProtocolConfig


def step_ms(members: int, rows: int = 13_000, batch: int = 512, repeats: int = 100) -> float:
    torch.manual_seed(0)
    x, y = torch.randn(rows, 7), torch.randn(rows, 2)
    sizes = (7, 32, 32, 2)
    ws = [torch.randn(members, a, b, requires_grad=True) for a, b in zip(sizes[:-1], sizes[1:])]
    bs = [torch.zeros(members, 1, b, requires_grad=True) for b in sizes[1:]]
    opt = torch.optim.Adam(ws + bs, lr=3e-3, fused=True)
    order = torch.randint(0, rows, (members, batch))

    def step() -> None:
        h = x[order]
        for i, (w, b) in enumerate(zip(ws, bs)):
            h = torch.baddbmm(b, h, w)
            if i < 2:
                h = torch.tanh(h)
        loss = (h - y[order]).square().mean(dim=(1, 2))
        opt.zero_grad(set_to_none=True)
        loss.sum().backward()
        opt.step()

    for _ in range(10):
        step()
    t0 = time.perf_counter()
    for _ in range(repeats):
        step()
    return (time.perf_counter() - t0) / repeats * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("1. one Adam step, 512 rows, hidden (32, 32), one thread")
    for m in (5, 10, 25, 50):
        ms = step_ms(m)
        print(f"   M = {m:2d}: {ms:6.2f} ms a step, {ms / m:5.3f} ms per member")
    print("2. fit_arrays, default EnsembleConfig, every max_epochs epoch run (on the paper's data the validation "
          "loss still falls at epoch 60: no member stops early)")
    rng = np.random.default_rng(0)
    per_row_epoch = []
    config = EnsembleConfig()
    every_epoch = EnsembleConfig(patience=config.max_epochs)
    for n in (10_000, 20_000):
        obs, act = rng.normal(size=(n, 7)), rng.normal(size=(n, 2))
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            _, _, _, report = fit_arrays(obs, act, every_epoch, None)
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
        per_row_epoch.append(t / (report.epochs_run * report.n_train))
        print(f"   {n:6d} rows: {t:6.2f} s ({report.epochs_run} epochs)")
    protocol, cost = ProtocolConfig(), statistics.mean(per_row_epoch)
    rows = [protocol.seed_labels] + [protocol.seed_labels + protocol.labels_per_epoch * i
                                     for _ in range(len(protocol.methods)) for i in range(1, protocol.epochs + 1)]
    train_rows = sum(r * (1 - config.validation_fraction) for r in rows)
    cores = os.cpu_count() or 1
    floor = train_rows * config.max_epochs * cost * len(protocol.seeds)
    print(f"3. the main job's training floor: {len(rows)} fits a seed x {len(protocol.seeds)} seeds, "
          f"{floor:.0f} s of work, {floor / min(cores, len(protocol.seeds)):.0f} s wall on {cores} cores")


if __name__ == "__main__":
    main()
