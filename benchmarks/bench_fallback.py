"""The test-time fallback's drives stepped together (hgd.algorithms.together.drive_groups) against
the per-drive loop they replaced (collect on a WeaveSim, one policy after another), on the fallback
stage's own workload: every tau multiple of eval.fallback.multiples (and eval.fallback.tau_multiple)
for both fallbacks, brake and expert, over the paper drive's episodes (final_episodes).

    python benchmarks/bench_fallback.py [--repeats N]

The novice: the default EnsembleConfig trained on 2,000 expert labels (as bench_batch); tau: the
median of its doubt on those labels (so that the fallback engages and hands back). Prints the
median wall time of N runs of each path, the ratio, and whether every policy's Records are the same
bytes (they must).
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_batch import median_time  # benchmarks/ is the script's folder

from hgd.algorithms.rollout import collect
from hgd.algorithms.together import drive_groups
from hgd.evaluation import EvalConfig
from hgd.evaluation.driving import final_episodes
from hgd.evaluation.fallback import FALLBACKS, FallbackPolicy
from hgd.experts.human import HumanConfig
from hgd.novice import EnsembleConfig
from hgd.protocol import ExpertSetup, collect_seed_data, train_novice
from hgd.world import WorldConfig
from hgd.world.sim import WeaveSim


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    world, ev = WorldConfig(), EvalConfig()
    data = collect_seed_data(world, ExpertSetup(), 2000, 1)
    novice, _ = train_novice(data, EnsembleConfig(seed=1))
    tau = float(np.median(novice.act_and_doubt_rows(data.obs)[1]))
    episodes = final_episodes(world, ev)
    ideal = HumanConfig(reaction_delay=0, steering_noise=0, wheel_time_constant=0, overcorrection=0,
                        lane_change_spread=0)
    multiples = sorted({*ev.fallback.multiples, ev.fallback.tau_multiple})
    policies = [FallbackPolicy(novice, f, tau, m, person=ideal, hold_s=ev.fallback.hold_s)
                for f in FALLBACKS for m in multiples]

    def alone():
        return [collect(WeaveSim(world=world), p.controller(world), p.gate(world.dt), novice, seed=0, epoch=0,
                        episodes=episodes) for p in policies]

    def together():
        return drive_groups(novice, world, [(episodes, [p.seat(world) for _ in episodes]) for p in policies])

    one, t_alone = median_time(alone, args.repeats)
    batch, t_together = median_time(together, args.repeats)
    steps = sum(len(r) for r in one)
    same = all(a.to_bytes() == b.to_bytes() for a, b in zip(one, batch))
    engaged = sum(int(r.takeover.sum()) for r in one)
    print(f"{len(policies)} policies x {len(episodes)} episodes, {steps} steps, {engaged} engagements, "
          f"repeats {args.repeats}: per drive {t_alone:6.2f} s, together {t_together:6.2f} s, "
          f"ratio {t_alone / t_together:4.1f}x, same records: {same}")


if __name__ == "__main__":
    main()
