"""R5 (the paper's hypothesis): does DAgger's instability come from labels degraded under shared control?

For every DAgger rollout step of a finished main job (outputs/, all seeds and epochs), compares the
simulated human's label with what pi_H (the scripted expert, no human imperfections) would command
in the same state, split by whether the human's command was executed that step; BC's labels (always
executed) and HG-DAgger's are the references. Then drives each DAgger novice N_2..N_6 of seed 1 on
the first test episode and prints how long it stays on the road and its mean |steering|.

    python benchmarks/diagnose_dagger.py [outputs]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from hgd.algorithms.records import Records
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import drive_episodes, final_episodes
from hgd.experts.scripted import ScriptedExpert
from hgd.novice.ensemble import Ensemble
from hgd.world.config import WorldConfig
from hgd.world.layout import random_layout


def label_deviation(records: Records, expert: ScriptedExpert, world: WorldConfig) -> np.ndarray:
    layouts: dict[int, object] = {}
    out = np.empty(len(records.obs))
    for k in range(len(records.obs)):
        seed = int(records.seed[k])
        if seed not in layouts:
            layouts[seed] = random_layout(world, np.random.default_rng(seed))
        out[k] = abs(float(records.expert_action[k, 0]) - expert.act(tuple(records.state[k]), layouts[seed])[0])
    return out


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs")
    world = WorldConfig()
    expert = ScriptedExpert(world)
    print("| method | epoch | label − π_H steering, executed (rad) | not executed (rad) | expert share |")
    print("|---|---|---|---|---|")
    for m in ("bc", "dagger", "hgdagger"):
        for i in range(1, 6):
            executed, not_executed, share = [], [], []
            for path in sorted((root / m / f"epoch_{i}" / "rollouts").glob("seed_*.npz")):
                r = Records.from_bytes(path.read_bytes())
                dev = label_deviation(r, expert, world)
                executed.append(dev[r.labelled & r.expert_in_control])
                not_executed.append(dev[r.labelled & ~r.expert_in_control])
                share.append(r.expert_in_control.mean())
            a, b = np.concatenate(executed), np.concatenate(not_executed)
            print(f"| {m} | {i} | {a.mean():.4f} (n={a.size}) | {b.mean() if b.size else float('nan'):.4f} (n={b.size}) | "
                  f"{np.mean(share):.2f} |")
    episode = final_episodes(world, EvalConfig())[:1]
    print("\nDAgger's novices of seed 1 on the first test episode:")
    for i in range(0, 6):
        path = root / ("seed/novices" if i == 0 else f"dagger/epoch_{i}/novices") / "seed_1.safetensors"
        drive = drive_episodes(Ensemble.from_bytes(path.read_bytes()), world, episode)
        print(f"  N_{i + 1}: {len(drive.obs)} steps before the drive ended, mean |steering| "
              f"{np.abs(drive.executed_action[:, 0]).mean():.3f} rad, departures {int(drive.departure_start.sum())}")


if __name__ == "__main__":
    main()
