"""Gate decision time per step: what each method's gate adds to one step of the rollout loop.

    python benchmarks/bench_gates.py [--quick]

Inputs are recorded from a drive of pi_H on one road of the paper's world (states, layout,
observations, expert commands); the novice's commands are the expert's plus noise and its
doubts lognormal around 1e-4 (the paper-config N_1's range), so every branch of the robot-gated
gates is taken. ThriftyDAgger's critic Q_R has the default sizes (its weights untrained: the cost of
a step does not depend on them), its thresholds quantiles of its own estimates. One call is observe
(for the gates that define it) + decide, timed individually. Target: <= 20 us median (ThriftyDAgger
evaluates its twin critics at every step: its own line says what that costs).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hgd.algorithms.critic import Transitions
from hgd.algorithms.critic_training import train_critic
from hgd.algorithms.gates import CoinFlipGate, ExpertOnlyGate, HumanGatedGate, NoviceOnlyGate
from hgd.algorithms.robot import EnsembleDAggerGate, RobotGateConfig
from hgd.algorithms.thrifty import ThriftyDAggerGate, Thresholds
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
    acts = np.asarray(commands, np.float32)
    zeros = np.zeros(len(acts), np.float32)
    config = RobotGateConfig(critic_steps=0)
    critic, _ = train_critic(Transitions(observations, acts, observations, zeros, zeros), acts, config, seed=0)
    estimates = critic.safety(observations, novice)
    thresholds = Thresholds(float(np.quantile(doubts, 0.95)), float(np.quantile(estimates, 0.05)),
                            float(np.median(estimates)), 4e-4)
    gates = {
        "bc (ExpertOnlyGate)": ExpertOnlyGate(),
        "eval (NoviceOnlyGate)": NoviceOnlyGate(),
        "dagger (CoinFlipGate)": CoinFlipGate(0.5),
        "hgdagger (HumanGatedGate)": HumanGatedGate(world),
        "ensembledagger": EnsembleDAggerGate(1e-3, 0.05),
        "thriftydagger (twin critics)": ThriftyDAggerGate(thresholds, critic, config),
        "fallback (FallbackGate)": FallbackGate(3e-3, 1e-3),
    }
    print(f"{len(inputs)} recorded steps, {calls} timed calls per gate; critic {config.critic_hidden} x 2")
    for name, gate in gates.items():
        median, p90 = per_step_us(gate, inputs, layout, calls)
        print(f"{name:30s} median {median:6.2f} us (p90 {p90:6.2f})   target <= 20 us")


if __name__ == "__main__":
    main()
