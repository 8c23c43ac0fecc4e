"""Time the full paper protocol in process and report what it learned.

    python benchmarks/bench_protocol.py [--seed 0] [--eval-roads 4]

Default world, the default expert (HumanConfig(): the `human` preset's person), ProtocolConfig()
(|D_BC| = 10 000, K = 5 epochs of 2 000 labels), EnsembleConfig() for every novice:

  seed        D_BC by expert-only driving
  N_1         the shared first novice, trained on D_BC
  bc, dagger, hgdagger   epochs 1..K from N_1 (run_method; training time from each epoch's
                         TrainingReport, rollout and aggregation the rest of the epoch)

Then prints the label counts per epoch, HG-DAgger's interventions per metre and tau,
and the collision and departure rates per metre of N_1 and of each method's final
novice N_{K+1} driving alone (no intervention) on fixed roads (seeds 1000, 1001, ...).
Target: the whole protocol in <= 3 minutes on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from hgd.algorithms.methods import PAPER_METHODS  # noqa: E402
from hgd.novice.ensemble import Ensemble, EnsembleConfig  # noqa: E402
from hgd.protocol import (  # noqa: E402
    Epoch,
    ExpertSetup,
    MethodRun,
    MethodSetup,
    ProtocolConfig,
    RunConfig,
    collect_seed_data,
    interventions_per_metre,
    run_method,
    train_novice,
    training_seed,
)
from hgd.world.config import WorldConfig  # noqa: E402
from hgd.world.sim import WeaveSim  # noqa: E402

TARGET_S = 180.0


def drive_alone(novice: Ensemble, world: WorldConfig, road_seeds: list[int]) -> dict[str, float]:
    """The novice drives every road to its end (or truncation) with nobody to take over."""
    collisions = departures = steps = 0
    metres = 0.0
    for s in road_seeds:
        env = WeaveSim(world=world)
        obs, _ = env.reset(seed=s)
        done = False
        while not done:
            action, _ = novice.act_and_doubt(obs)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            done = terminated or truncated
        collisions += info["collisions"]
        departures += info["departures"]
        metres += info["travelled"]
    return {
        "collisions": collisions,
        "departures": departures,
        "metres": metres,
        "steps": steps,
        "collisions_per_m": collisions / metres if metres > 0 else float("nan"),
        "departures_per_m": departures / metres if metres > 0 else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-roads", type=int, default=4)
    args = parser.parse_args()

    world, setup, protocol, ensemble = WorldConfig(), ExpertSetup(), ProtocolConfig(), EnsembleConfig()
    seed = args.seed
    print(f"hgd full protocol: seed {seed}, person {setup.human}, |D_BC| = {protocol.seed_labels}, "
          f"K = {protocol.epochs} epochs x {protocol.labels_per_epoch} labels, ensemble {ensemble.members} x "
          f"{ensemble.hidden} ({ensemble.max_epochs} max epochs), {os.cpu_count()} CPU(s)")

    timings: list[tuple[str, float]] = []
    t_start = time.perf_counter()

    t0 = time.perf_counter()
    seed_data = collect_seed_data(world, setup, protocol.seed_labels, seed, max_steps=protocol.max_seed_steps)
    timings.append(("seed collection (D_BC)", time.perf_counter() - t0))

    t0 = time.perf_counter()
    first_novice, report = train_novice(seed_data, dataclasses.replace(ensemble, seed=training_seed(seed, None, 0)),
                                         world=world)
    timings.append(("N_1 training", time.perf_counter() - t0))

    runs: dict[str, MethodRun] = {}
    for name in PAPER_METHODS:
        train_s = [0.0]

        def on_epoch(i: int, epoch: Epoch, train_s: list[float] = train_s) -> None:
            train_s[0] += epoch.report.wall_time_s

        t0 = time.perf_counter()
        runs[name] = run_method(RunConfig(world, setup, protocol, seed, ensemble), MethodSetup(name), seed_data,
                                first_novice, on_epoch=on_epoch)
        epoch_s = runs[name].timings["epoch_s"]
        timings.append((f"{name}: rollouts", epoch_s - train_s[0]))
        timings.append((f"{name}: training", train_s[0]))
        timings.append((f"{name}: total", time.perf_counter() - t0))
    total = time.perf_counter() - t_start

    print("\n== time ==")
    for label, seconds in timings:
        print(f"  {label:<26} {seconds:8.2f} s")
    verdict = "within" if total <= TARGET_S else "OVER"
    print(f"  {'protocol total':<26} {total:8.2f} s   ({verdict} the {TARGET_S:.0f} s target)")
    print(f"  (D_BC: {len(seed_data)} steps, {seed_data.summary()['rollouts']} roads; "
          f"N_1 trained {report.epochs_run} epochs on {report.n_train} rows)")

    epochs = range(1, protocol.epochs + 1)
    print("\n== labels ==")
    print("  |D| each novice was trained on (N_1 .. N_K+1):")
    for name, run in runs.items():
        print(f"    {name:<9} " + " ".join(f"{c:>7}" for c in run.label_counts))
    print("  labels gathered / steps taken per epoch:")
    for name, run in runs.items():
        print(f"    {name:<9} " + " ".join(f"{r.n_labels:>5}/{len(r):<6}" for r in run.rollouts))
    print("  expert share of executed steps per epoch:")
    for name, run in runs.items():
        print(f"    {name:<9} " + " ".join(f"{r.summary()['expert_share']:>7.3f}" for r in run.rollouts))

    hg = runs["hgdagger"]
    print("\n== HG-DAgger ==")
    print("  epoch   takeovers   metres     interventions/m")
    for epoch, records in zip(epochs, hg.rollouts):
        s = records.summary()
        print(f"  {epoch:>5} {s['takeovers']:>11} {s['metres']:>9.1f} {interventions_per_metre(records):>16.5f}")
    fit = hg.threshold
    if fit is None:
        print("  tau: none (no takeovers)")
    else:
        note = f"; {fit.note}" if fit.note else ""
        print(f"  tau = {fit.tau:.6g} (mean of the last {fit.used} of {fit.interventions} interventions{note})")

    road_seeds = list(range(1000, 1000 + args.eval_roads))
    print(f"\n== driving alone on roads {road_seeds[0]}..{road_seeds[-1]} (no intervention) ==")
    print(f"  {'novice':<18} {'metres':>8} {'collisions':>10} {'departures':>10} {'coll/m':>9} {'dep/m':>9}   eval s")
    novices = [("N_1 (shared)", first_novice)] + [(f"{n} N_{protocol.epochs + 1}", r.novices[-1]) for n, r in runs.items()]
    for label, novice in novices:
        t0 = time.perf_counter()
        e = drive_alone(novice, world, road_seeds)
        print(f"  {label:<18} {e['metres']:>8.0f} {e['collisions']:>10} {e['departures']:>10} "
              f"{e['collisions_per_m']:>9.5f} {e['departures_per_m']:>9.5f}   {time.perf_counter() - t0:6.2f}")


if __name__ == "__main__":
    main()
