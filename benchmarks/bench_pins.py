"""What the pinned CPU code paths (pipeline.base.cpu) cost: the work the pins touch -- a novice's fit
(torch) and a rollout with the novice acting (numpy) -- in one process, timed from outside.

    farm-bench -n 5 --timeout 900 --vs 'env HGD_PIN_CPU=0 python benchmarks/bench_pins.py' -- python benchmarks/bench_pins.py

runs it with the pins (A) and without (B) in turn; the median ratio A/B is the pins' cost. It prints
the fit's validation MSE and the rollout's label count, so the two runs' results can be compared too.
"""

from __future__ import annotations

import pipeline  # noqa: F401 -- pins (unless HGD_PIN_CPU=0) before numpy and torch

import os

import numpy as np

from hgd.protocol import ExpertSetup, collect_seed_data, train_novice
from hgd.novice import EnsembleConfig
from hgd.world.config import WorldConfig


def main() -> None:
    world = WorldConfig()
    data = collect_seed_data(world, ExpertSetup(), 4000, seed=3)  # pi_H's rollouts: numpy, the simulator
    novice, report = train_novice(data, EnsembleConfig(max_epochs=30, patience=1000, seed=3), world=world)
    doubts = novice.act_and_doubt_rows(np.asarray(data.obs[:2000], dtype=np.float32))[1]
    import torch

    print(f"pins {os.environ.get('HGD_PIN_CPU', '1')} capability {torch.backends.cpu.get_cpu_capability()} "
          f"val_mse {np.mean(report.best_val_loss)!r} doubt_sum {float(np.sum(doubts))!r} labels {int(data.labelled.sum())}")


if __name__ == "__main__":
    main()
