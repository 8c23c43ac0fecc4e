"""Test drives stepped together (hgd.evaluation.driving.drive_together on hgd.world.batch.BatchSim)
against today's per-drive loop (collect on a WeaveSim), on the same episodes of the paper world.

    python benchmarks/bench_batch.py [--repeats N] [--episodes 8 100]

The novice: the default EnsembleConfig trained on 2,000 expert labels (as bench_evaluation).
The episodes: fixed_episodes(world, EvalConfig(), n, seed=0), random starts, to the road's end.
Prints, per episode count, the median wall time of N runs of each path, the ratio, and whether
the two gave the same Records bytes (they must). Target: >= 5x at 100 episodes.
"""

from __future__ import annotations

import argparse
import statistics
import time

from hgd.evaluation import EvalConfig, drive_episodes, fixed_episodes
from hgd.novice import EnsembleConfig
from hgd.protocol import ExpertSetup, collect_seed_data, train_novice
from hgd.world import WorldConfig


def median_time(fn, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--episodes", type=int, nargs="+", default=[8, 100])
    args = parser.parse_args()

    world = WorldConfig()
    data = collect_seed_data(world, ExpertSetup(), 2000, 1)
    novice, _ = train_novice(data, EnsembleConfig(seed=1), world=world)
    print(f"novice: {novice!r}, world: road_length {world.road_length:g} m, repeats: {args.repeats}")
    obs = data.obs[:100]
    for name, fn in (("act_and_doubt one row at a time (float64)", lambda: [novice.act_and_doubt(o) for o in obs]),
                     ("act_and_doubt_rows (float64, the same bits)", lambda: novice.act_and_doubt_rows(obs)),
                     ("act_and_doubt on the batch (float32)", lambda: novice.act_and_doubt(obs))):
        _, t = median_time(lambda: [fn() for _ in range(20)], args.repeats)
        print(f"novice, 100 observations: {name:44s} {t / 20 / 100 * 1e6:6.2f} us/row")
    for n in args.episodes:
        episodes = fixed_episodes(world, EvalConfig(), n, seed=0)
        alone, t_alone = median_time(lambda: drive_episodes(novice, world, episodes, together=False), args.repeats)
        together, t_together = median_time(lambda: drive_episodes(novice, world, episodes, together=True), args.repeats)
        same = together.to_bytes() == alone.to_bytes()
        print(f"{n:4d} episodes, {len(alone):6d} steps: per drive {t_alone:7.2f} s ({t_alone / len(alone) * 1e6:5.1f} us/step), "
              f"together {t_together:6.2f} s ({t_together / len(alone) * 1e6:5.1f} us/step), "
              f"ratio {t_alone / t_together:5.1f}x, same records: {same}")


if __name__ == "__main__":
    main()
