"""The novice's input scale (issue 23): N_1 trained on D_BC with the physical scale (the world's feature
ranges, hgd.world.observation.feature_ranges) against the data's spread, in worlds where the expert brakes
on a few steps so that the speed barely varies in D_BC.

Prints, per world and seed: the speed's spread in D_BC, N_1's validation MSE (normalised action units) and
the mean change of its steering when only the speed input goes from 4 to 5 m/s (the paper's S), over every
fifth row of D_BC.

    python benchmarks/bench_input_scale.py [--seeds 1 2] [--labels 10000]
"""

from __future__ import annotations

import argparse

import numpy as np

from hgd.novice.ensemble import Ensemble, EnsembleConfig
from hgd.protocol import ExpertSetup, collect_seed_data, training_seed
from hgd.world.config import WorldConfig
from hgd.world.observation import feature_ranges

WORLDS = ({}, {"obstacle_spacing": 25.0}, {"lane_width": 3.5, "obstacle_spacing": 26.0})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--labels", type=int, default=10_000)
    args = parser.parse_args()
    for overrides in WORLDS:
        world = WorldConfig(**overrides)
        for seed in args.seeds:
            data = collect_seed_data(world, ExpertSetup(), args.labels, seed)
            obs, actions = data.training_arrays()
            rows = obs.astype(np.float64)[::5]
            slow, fast = rows.copy(), rows.copy()
            slow[:, 2], fast[:, 2] = 4.0, 5.0
            for name, scale in (("physical", feature_ranges(world)), ("spread", None)):
                novice, report = Ensemble.fit(obs, actions, EnsembleConfig(seed=training_seed(seed, None, 0)),
                                              obs_range=scale)
                moved = float(np.abs(novice.act(fast)[:, 0] - novice.act(slow)[:, 0]).mean())
                print(f"{overrides or 'paper world'} seed {seed} {name:8s}: speed spread {obs[:, 2].std():.4f} m/s, "
                      f"val MSE {np.mean(report.best_val_loss):.4f}, steering change 4 -> 5 m/s {moved:.4f} rad",
                      flush=True)


if __name__ == "__main__":
    main()
