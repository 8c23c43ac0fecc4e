"""ThriftyDAgger's risk critic against the novice's own training, epoch by epoch, at the paper's sizes.

    python benchmarks/bench_critic.py [--epochs 2] [--repeats 3] [--quick] [--out benchmarks/results/critic.json]

Paper world and protocol sizes (D_BC 10,000 labels, 2,000 labels per epoch, at most 40,000 steps),
default settings (EnsembleConfig, RobotGateConfig), training seed 1. For epoch i = 1..epochs:
the critic stage's work (N_i's novice-only episodes, then the critic's training on D_BC, the earlier
rollouts and every novice-only episode so far) and the train stage's (N_{i+1} fit on D), each
repeated --repeats times, alternating, on the same process (so a loaded machine slows both alike).
Prints the medians and the ratio critic training / novice training (the bound, issue 34: <= 1.5), and
the critic stage's whole time (episodes included) beside it, and writes them (with the commit and the
machine) to --out. --quick: 3,000 seed labels, 500 per epoch.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

from hgd.algorithms.critic_training import train_critic
from hgd.algorithms.methods import Need
from hgd.algorithms.robot import RobotGateConfig
from hgd.novice import EnsembleConfig
from hgd.protocol import (
    ExpertSetup,
    MethodSetup,
    ProtocolConfig,
    RunConfig,
    aggregate,
    collect_seed_data,
    make_gate,
    rollout_epoch,
    train_novice,
    training_seed,
)
from hgd.protocol.critic import critic_data, critic_epoch
from hgd.world import WorldConfig

METHOD = "thriftydagger"
ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args()
    seed_labels, labels, steps = (3_000, 500, 10_000) if args.quick else (10_000, 2_000, 40_000)
    world, setup, robot, seed = WorldConfig(), ExpertSetup(), RobotGateConfig(), 1
    seed_data = collect_seed_data(world, setup, seed_labels, seed)
    first, _ = train_novice(seed_data, EnsembleConfig(seed=training_seed(seed, None, 0)), world=world)
    novice, dataset, history, episodes, critic = first, seed_data, [], [], None
    rows = []
    print(f"critic {robot.critic_hidden} x2 (+2 targets), {robot.critic_steps} steps of {robot.critic_batch}; "
          f"novice {EnsembleConfig().members} x {EnsembleConfig().hidden}; D_BC {seed_labels} labels; "
          f"repeats {args.repeats}")
    for epoch in range(1, args.epochs + 1):
        t0 = time.perf_counter()
        made = critic_epoch(world, METHOD, robot, novice, epoch, seed, seed_data=seed_data, history=history,
                            earlier_episodes=episodes, previous=critic)
        stage = time.perf_counter() - t0
        data = critic_data([seed_data, *history, *episodes, made.episodes], robot.success_horizon)
        next_actions = novice.act(data.next_obs).astype("float32")
        gate_critic, critic_times, novice_times = made.critic, [made.wall_time_s], []
        inputs = {Need.HISTORY: tuple(history), Need.FIRST_NOVICE: first, Need.SEED_DATA: seed_data,
                  Need.CRITIC: gate_critic}
        run = RunConfig(world, setup, ProtocolConfig(labels_per_epoch=labels, max_steps_per_epoch=steps), seed)
        rollout = rollout_epoch(run, make_gate(world, setup, MethodSetup(METHOD), epoch, inputs), novice, epoch)
        after = aggregate([dataset, rollout])
        config = dataclasses.replace(EnsembleConfig(), seed=training_seed(seed, METHOD, epoch))
        trained = None
        for k in range(args.repeats):
            t0 = time.perf_counter()
            trained, _ = train_novice(after, config, world=world)
            novice_times.append(time.perf_counter() - t0)
            if k + 1 < args.repeats:
                critic_times.append(train_critic(data, next_actions, robot, 7 + k, critic)[1])
        c, n = statistics.median(critic_times), statistics.median(novice_times)
        print(f"epoch {epoch}: critic training {c:6.2f} s on {len(data.obs):7d} transitions "
              f"({made.critic.report['successes']} successes, {made.critic.report['terminal_failures']} failures); "
              f"novice training {n:6.2f} s on {after.n_labels:6d} labels; ratio {c / n:4.2f}; "
              f"critic stage with its {robot.novice_episodes} episodes ({len(made.episodes)} steps) {stage:6.2f} s; "
              f"rollout {len(rollout)} steps, {int(rollout.takeover.sum())} takeovers")
        rows.append({"epoch": epoch, "critic_training_s": critic_times, "novice_training_s": novice_times,
                     "critic_median_s": c, "novice_median_s": n, "ratio": c / n, "transitions": len(data.obs),
                     "labels": after.n_labels, "critic_stage_s": stage, "episode_steps": len(made.episodes),
                     "critic_final_loss": made.critic.report["final_loss"], "rollout_steps": len(rollout),
                     "rollout_takeovers": int(rollout.takeover.sum())})
        history, episodes = [*history, rollout], [*episodes, made.episodes]
        critic, dataset, novice = made.critic, after, trained
    worst = max(r["ratio"] for r in rows)
    print(f"worst ratio {worst:4.2f} (bound 1.5)")
    if args.out is not None:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip()
        out = {"commit": commit, "machine": f"{platform.machine()}, {os.cpu_count()} CPU(s), one thread",
               "command": "python benchmarks/bench_critic.py " + " ".join(
                   [f"--epochs {args.epochs}", f"--repeats {args.repeats}", *(["--quick"] if args.quick else [])]),
               "critic": {"hidden": list(robot.critic_hidden), "steps": robot.critic_steps, "batch": robot.critic_batch,
                          "polyak": robot.critic_polyak},
               "seed_labels": seed_labels, "labels_per_epoch": labels, "epochs": rows, "worst_ratio": worst,
               "bound": 1.5}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
