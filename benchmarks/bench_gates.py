"""Gate decision time per step: what each method's gate adds to one step of the rollout loop.

    python benchmarks/bench_gates.py [--quick]

Inputs are recorded from a drive of pi_H on one road of the paper's world (states, layout,
observations, expert commands); the novice's commands are the expert's plus noise and its
doubts lognormal around 1e-4 (the paper-config N_1's range), so every branch of the robot-gated
gates is taken. ThriftyDAgger's risk model is a fitted, non-constant RiskModel. One call is
observe (for the gates that define it) + decide, timed individually. Target: <= 20 us median.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hgd.algorithms.gates import (
    CoinFlipGate,
    EnsembleDAggerGate,
    ExpertOnlyGate,
    HumanGatedGate,
    NoviceOnlyGate,
    ThriftyDAggerGate,
)
from hgd.algorithms.risk import RiskModel
from hgd.evaluation.fallback import FallbackGate
from hgd.experts.scripted import ScriptedExpert
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim


def recorded_drive(world: WorldConfig, steps: int, seed: int):
    """(states, observations, expert commands) of pi_H driving `steps` steps of one road, and its layout."""
    sim, expert = WeaveSim(world=world), ScriptedExpert(world)
    obs, _ = sim.reset(seed=seed)
    states, observations, commands = [], [], []
    for _ in range(steps):
        state = tuple(float(v) for v in sim.state)
        command = expert.act(state, sim.layout)
        states.append(state)
        observations.append(obs)
        commands.append(command)
        obs, _, terminated, truncated, _ = sim.step(command)
        if terminated or truncated:
            break
    return states, np.asarray(observations), commands, sim.layout


def per_step_us(gate, inputs, layout, calls: int) -> tuple[float, float]:
    """Median and 90th percentile of observe + decide, in microseconds."""
    observe, decide = getattr(gate, "observe", None), gate.decide
    gate.reset(0)
    clock = time.perf_counter_ns
    times = []
    n = len(inputs)
    for i in range(calls + 200):
        state, obs, novice, doubt, expert = inputs[i % n]
        t0 = clock()
        if observe is not None:
            observe(obs, novice, doubt, expert)
        decide(state, layout)
        if i >= 200:  # the first 200 warm caches
            times.append(clock() - t0)
    times.sort()
    return times[len(times) // 2] / 1e3, times[int(0.9 * len(times))] / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls (a smoke run)")
    args = parser.parse_args()
    calls = 5_000 if args.quick else 50_000

    world = WorldConfig()
    states, observations, commands, layout = recorded_drive(world, 2000, seed=7)
    rng = np.random.default_rng(0)
    novice = np.asarray(commands) + rng.normal(0.0, [0.03, 0.01], size=(len(commands), 2))
    doubts = rng.lognormal(np.log(1e-4), 1.5, size=len(commands))
    inputs = [(s, o, a, float(d), e) for s, o, a, d, e in zip(states, observations, novice, doubts, commands)]
    failure = np.minimum(observations[:, 5], observations[:, 6]) < 6.0  # a stand-in outcome to fit on
    risk = RiskModel.fit(observations, failure)
    estimates = risk.predict(observations)
    gates = {
        "bc (ExpertOnlyGate)": ExpertOnlyGate(),
        "eval (NoviceOnlyGate)": NoviceOnlyGate(),
        "dagger (CoinFlipGate)": CoinFlipGate(0.5),
        "hgdagger (HumanGatedGate)": HumanGatedGate(world),
        "ensembledagger": EnsembleDAggerGate(1e-3, 0.05),
        "thriftydagger, no risk model": ThriftyDAggerGate(float(np.quantile(doubts, 0.95)), 0.02),
        "thriftydagger, risk model": ThriftyDAggerGate(float(np.quantile(doubts, 0.95)), 0.02, risk,
                                                       float(np.quantile(estimates, 0.95)),
                                                       float(np.median(estimates))),
        "fallback (FallbackGate)": FallbackGate(3e-3, 1e-3),
    }
    print(f"{len(inputs)} recorded steps, {calls} timed calls per gate; risk model on {risk.rows} rows "
          f"({risk.positives} failures)")
    for name, gate in gates.items():
        median, p90 = per_step_us(gate, inputs, layout, calls)
        print(f"{name:30s} median {median:6.2f} us (p90 {p90:6.2f})   target <= 20 us")


if __name__ == "__main__":
    main()
