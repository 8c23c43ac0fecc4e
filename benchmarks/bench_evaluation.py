"""Speed of the evaluation with a quickly trained small novice: risk maps and the
classification sweep (Fig. 8), a learning-curve point (Figs. 3-4), driving performance
(Table II) and the safety evaluation (Table I).

    python benchmarks/bench_evaluation.py [--repeats N]

Target: risk maps + classification sweep over 40 layouts <= 60 s on 2 cores. Prints the
median of N runs for the sweep and single timings for the rest (they are deterministic).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from hgd.evaluation import (
    EvalConfig,
    classification_sweep,
    driving_performance,
    fixed_layouts,
    learning_curve_point,
    safety_evaluation,
    sample_initialisations,
    threshold_grid,
)
from hgd.novice import EnsembleConfig
from hgd.protocol import ExpertSetup, collect_seed_data, train_novice
from hgd.world import WorldConfig


def timed(fn):
    t0 = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    world, config = WorldConfig(), EvalConfig()
    data, t_seed = timed(lambda: collect_seed_data(world, ExpertSetup(), 2000, 1))
    (novice, _), t_train = timed(lambda: train_novice(data, EnsembleConfig(seed=1), world=world))
    print(f"novice: {novice!r}; 2,000 seed labels in {t_seed:.2f} s, trained in {t_train:.2f} s")

    # tau: the median doubt over S, so that both sides of it are well populated
    probe = sample_initialisations(novice, world, 1e9, 1000, seed=0, config=config)
    tau = float(np.median(probe.inside.doubts))
    print(f"tau (median doubt over S) = {tau:.4g}")

    grid = config.classification
    thresholds = threshold_grid(grid.threshold_min, grid.threshold_max, grid.thresholds_per_decade)
    times = []
    for _ in range(args.repeats):
        sweep, t = timed(lambda: classification_sweep(novice, world, config.classification.layouts,
                                                      config.layout_seed, thresholds, config))
        times.append(t)
    pixels = sweep["pixels"]
    print(f"risk maps + classification sweep, {config.classification.layouts} layouts, {pixels:,} pixels, "
          f"{len(thresholds)} thresholds: median {statistics.median(times):.2f} s of {args.repeats} "
          f"(target <= 60 s); best threshold {sweep['best_threshold']:.4g} "
          f"(micro F1 {max(sweep['micro_f1']):.3f})")

    layouts = fixed_layouts(world, config.curve_starts, config.layout_seed)
    point, t = timed(lambda: learning_curve_point(novice, world, layouts))
    print(f"learning_curve_point, {len(layouts)} layouts x {world.road_length:.0f} m: {t:.2f} s "
          f"({point['metres']:.0f} m, {point['collisions']} collisions, {point['departures']} departures)")

    finals = fixed_layouts(world, config.final.layouts, config.layout_seed)
    (table, _), t = timed(lambda: driving_performance(novice, world, finals, config.final.samples))
    print(f"driving_performance, {config.final.samples} samples on {len(finals)} layouts: {t:.2f} s "
          f"({table['collisions']} collisions, {table['departures']} departures)")

    n = config.safety.samples
    sample, t_sample = timed(lambda: sample_initialisations(novice, world, tau, n, seed=config.layout_seed,
                                                            config=config))
    result, t_eval = timed(lambda: safety_evaluation(novice, world, sample, config.safety.horizon_s))
    print(f"safety: sampling {len(sample.inside)}+{len(sample.outside)} initialisations {t_sample:.2f} s "
          f"({sample.batches} batches, shortfall {sample.shortfall}); "
          f"{config.safety.horizon_s:.0f} s rollouts {t_eval:.2f} s")
    for name in ("inside", "outside"):
        g = result[name]
        print(f"  {name:7s} collision rate {g['collision_rate']:.3e}/m, departure rate {g['departure_rate']:.3e}/m, "
              f"departure duration {g['departure_duration_s']:.2f} s over {g['metres']:.0f} m")
    print("  ratios outside/inside: " + ", ".join(f"{k} {v:.2f}" for k, v in result["ratios"].items()))


if __name__ == "__main__":
    main()
