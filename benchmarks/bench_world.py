"""Benchmark of the driving world: env steps/s, highway-env's own physics as a baseline, expert costs.

    python benchmarks/bench_world.py [--repeats 7] [--steps 5000] [--baseline-steps 1000]

One core (sched_setaffinity to CPU 0 where available), no torch. Every number is a
median over repeats; resets and road rebuilds happen outside the timed spans.

1. hgd/Weave-v0 `env.step` on a 1 km road (default world, 30+ obstacles) and on a 10 km road
   with a constant action (0 rad, 4.5 m/s): the car drives straight through the obstacles
   in its lane, so collision tests run every substep. Targets: >= 5,000 steps/s on one core;
   10 km no slower than 1 km. Beside it, the bare simulator `WeaveSim.step` (what the
   rollout loop and the evaluation drive) on the same roads.
2. Baseline: highway-env's own road step on the same obstacles (a Road of two StraightLanes,
   the obstacles as highway_env Obstacle objects, an ego Vehicle); one env step = 2 substeps
   of ego.act / road.act / road.step(1/20). The obstacles are made non-solid so that the ego
   keeps driving through them as ours does (highway-env still tests every one for contact).
3. Per-call cost of ScriptedExpert.act, SimulatedHuman.act and HumanGate.update over the states
   of a gated drive (target <= 50 us each).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import hgd
from hgd.experts import HumanConfig, HumanGate, ScriptedExpert, SimulatedHuman
from hgd.world import WeaveSim, WorldConfig

ACTION = (0.0, 4.5)
WORLD_1KM = WorldConfig()
WORLD_10KM = WorldConfig(road_length=10000.0, time_limit=3000.0)


def pin_one_core() -> str:
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {0})
            return "pinned to CPU 0"
        except OSError as exc:  # pragma: no cover - restricted containers
            return f"not pinned ({exc})"
    return "not pinned (no sched_setaffinity)"


def median_rate(repeat: Callable[[], tuple[int, float]], repeats: int) -> float:
    """Median over repeats of steps / seconds, each repeat returning (steps, seconds); one warm-up first."""
    repeat()
    rates = []
    for _ in range(repeats):
        steps, seconds = repeat()
        rates.append(steps / seconds)
    return statistics.median(rates)


# -- 1. our env ---------------------------------------------------------------------------


def env_repeat(world: WorldConfig, steps: int, wrapped: bool, seed: int = 0) -> Callable[[], tuple[int, float]]:
    env = gym.make(hgd.ENV_ID, world=world)
    return stepping_repeat(env if wrapped else env.unwrapped, steps, seed)


def sim_repeat(world: WorldConfig, steps: int, seed: int = 0) -> Callable[[], tuple[int, float]]:
    return stepping_repeat(WeaveSim(world=world), steps, seed)


def stepping_repeat(target, steps: int, seed: int) -> Callable[[], tuple[int, float]]:
    """Time `steps` steps of the constant action on the road of `seed` (resets untimed)."""
    target.reset(seed=seed)
    target.step(ACTION)  # the passive checker inspects the first step: keep it outside timing

    def repeat() -> tuple[int, float]:
        target.reset(seed=seed)
        done, elapsed = 0, 0.0
        step = target.step
        while done < steps:
            t0 = time.perf_counter()
            n = 0
            while done + n < steps:
                _, _, term, trunc, _ = step(ACTION)
                n += 1
                if term or trunc:
                    break
            elapsed += time.perf_counter() - t0
            done += n
            if done < steps:
                target.reset(seed=seed)  # road end reached: untimed
        return done, elapsed

    return repeat


# -- 2. highway-env's own physics ---------------------------------------------------------------


def highway_repeat(world: WorldConfig, steps: int, seed: int = 0) -> tuple[Callable[[], tuple[int, float]], int]:
    from highway_env.road.lane import LineType, StraightLane
    from highway_env.road.road import Road, RoadNetwork
    from highway_env.vehicle.kinematics import Vehicle
    from highway_env.vehicle.objects import Obstacle

    env = gym.make(hgd.ENV_ID, world=world).unwrapped
    env.reset(seed=seed)
    layout = env.layout
    start_y = -world.lane_center(1)  # our right lane; highway-env's y points the other way

    net = RoadNetwork()
    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    for lane, lines in ((0, (c, s)), (1, (n, c))):
        y_he = -world.lane_center(lane)
        net.add_lane("a", "b", StraightLane([0.0, y_he], [world.road_length, y_he], width=world.lane_width, line_types=lines))
    road = Road(network=net, np_random=np.random.default_rng(seed), record_history=False)
    for ob in layout.obstacles:
        obj = Obstacle(road, [ob.x, -world.lane_center(ob.lane)])
        obj.LENGTH, obj.WIDTH = world.obstacle_length, world.obstacle_width
        obj.diagonal = float(np.hypot(obj.LENGTH, obj.WIDTH))
        obj.solid = False  # the ego drives through, as in our env; contact is still tested
        road.objects.append(obj)
    ego = Vehicle(road, [world.ego_start_x, start_y], 0.0, world.initial_speed)
    ego.LENGTH, ego.WIDTH = world.ego_length, world.ego_width
    ego.diagonal = float(np.hypot(ego.LENGTH, ego.WIDTH))
    road.vehicles.append(ego)
    h = 1.0 / world.simulation_frequency
    end = world.road_length - world.ego_length
    control = {"steering": 0.0, "acceleration": 0.0}

    def restart() -> None:
        ego.position = np.array([world.ego_start_x, start_y], dtype=float)
        ego.heading, ego.speed, ego.crashed = 0.0, world.initial_speed, False
        ego.on_state_update()

    def repeat() -> tuple[int, float]:
        restart()
        done, elapsed = 0, 0.0
        while done < steps:
            t0 = time.perf_counter()
            k = 0
            while done + k < steps and ego.position[0] < end:
                for _ in range(world.substeps):
                    ego.act(control)
                    road.act()
                    road.step(h)
                k += 1
            elapsed += time.perf_counter() - t0
            done += k
            if done < steps:
                restart()  # road end reached: untimed
        return done, elapsed

    return repeat, len(layout)


# -- 3. experts -----------------------------------------------------------------------------------


def gated_drive_states(seed: int = 0):
    """States of one 1 km drive by a wandering novice under the human gate (both gate branches)."""
    env = gym.make(hgd.ENV_ID).unwrapped
    w = env.world
    human = SimulatedHuman(ScriptedExpert(w), HumanConfig(), w.dt)
    gate = HumanGate(w)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    human.reset(seed)
    gate.reset()
    bias, states, takeovers = 0.0, [], 0
    while True:
        s = env.state
        states.append(s)
        a_h = human.act(s, env.layout)
        bias = 0.95 * bias + 0.05 * rng.normal(0, 0.3)
        ctrl, take = gate.update(s, env.layout)
        takeovers += take
        if ctrl:
            human.feedback(True)
        _, _, term, trunc, _ = env.step(a_h if ctrl else (bias, 4.5))
        if term or trunc:
            break
    return env, states, takeovers


def per_call_us(fn: Callable, states, layout, repeats: int, before: Callable[[], None] = lambda: None) -> float:
    times = []
    for _ in range(repeats):
        before()
        t0 = time.perf_counter()
        for s in states:
            fn(s, layout)
        times.append((time.perf_counter() - t0) / len(states) * 1e6)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=5000, help="env steps per repeat (ours)")
    parser.add_argument("--baseline-steps", type=int, default=1000, help="env steps per repeat (highway-env)")
    parser.add_argument("--baseline-repeats", type=int, default=5)
    args = parser.parse_args(argv)
    pinned = pin_one_core()

    rows: list[tuple[str, str, str]] = []
    ours_1 = median_rate(env_repeat(WORLD_1KM, args.steps, wrapped=False), args.repeats)
    ours_10 = median_rate(env_repeat(WORLD_10KM, args.steps, wrapped=False), args.repeats)
    ours_1w = median_rate(env_repeat(WORLD_1KM, args.steps, wrapped=True), args.repeats)
    sim_1 = median_rate(sim_repeat(WORLD_1KM, args.steps), args.repeats)
    sim_10 = median_rate(sim_repeat(WORLD_10KM, args.steps), args.repeats)
    hw_rep_1, n_1 = highway_repeat(WORLD_1KM, args.baseline_steps)
    hw_rep_10, n_10 = highway_repeat(WORLD_10KM, args.baseline_steps)
    hw_1 = median_rate(hw_rep_1, args.baseline_repeats)
    hw_10 = median_rate(hw_rep_10, args.baseline_repeats)

    env, states, takeovers = gated_drive_states()
    w, layout = env.world, env.layout
    expert = ScriptedExpert(w)
    human = SimulatedHuman(expert, HumanConfig(), w.dt)
    gate = HumanGate(w)
    us_expert = per_call_us(expert.act, states, layout, args.repeats)
    us_human = per_call_us(human.act, states, layout, args.repeats, before=lambda: human.reset(0))
    us_gate = per_call_us(gate.update, states, layout, args.repeats, before=gate.reset)

    rows += [
        ("Weave-v0 step, 1 km road", f"{n_1} obstacles", f"{ours_1:10,.0f} steps/s"),
        ("Weave-v0 step, 10 km road", f"{n_10} obstacles", f"{ours_10:10,.0f} steps/s"),
        ("  ratio 10 km / 1 km", "", f"{ours_10 / ours_1:10.2f}"),
        ("Weave-v0 via gym.make wrappers, 1 km", f"{n_1} obstacles", f"{ours_1w:10,.0f} steps/s"),
        ("WeaveSim step, 1 km road", f"{n_1} obstacles", f"{sim_1:10,.0f} steps/s"),
        ("WeaveSim step, 10 km road", f"{n_10} obstacles", f"{sim_10:10,.0f} steps/s"),
        ("highway-env road step, 1 km", f"{n_1} obstacles", f"{hw_1:10,.0f} steps/s"),
        ("highway-env road step, 10 km", f"{n_10} obstacles", f"{hw_10:10,.0f} steps/s"),
        ("  ratio 10 km / 1 km", "", f"{hw_10 / hw_1:10.2f}"),
        ("  ours / highway-env, 1 km", "", f"{ours_1 / hw_1:10.1f}x"),
        ("  ours / highway-env, 10 km", "", f"{ours_10 / hw_10:10.1f}x"),
        ("ScriptedExpert.act", f"{len(states)} states", f"{us_expert:10.1f} us/call"),
        ("SimulatedHuman.act (human)", f"{len(states)} states", f"{us_human:10.1f} us/call"),
        ("HumanGate.update", f"{takeovers} takeovers", f"{us_gate:10.1f} us/call"),
    ]
    print(f"bench_world: python {sys.version.split()[0]}, {pinned}, medians of {args.repeats} x {args.steps} steps "
          f"(highway-env: {args.baseline_repeats} x {args.baseline_steps}); action {ACTION}")
    width = max(len(r[0]) for r in rows)
    for name, detail, value in rows:
        print(f"  {name:<{width}}  {detail:>15}  {value}")
    checks = [
        (">= 5,000 env steps/s (1 km)", ours_1 >= 5000),
        (">= 5,000 env steps/s (10 km)", ours_10 >= 5000),
        ("10 km no slower than 1 km (within 5 %)", ours_10 >= 0.95 * ours_1),
        ("expert calls <= 50 us", max(us_expert, us_human, us_gate) <= 50.0),
        ("torch not imported", "torch" not in sys.modules),
    ]
    for name, ok in checks:
        print(f"  [{'ok' if ok else 'MISS'}] {name}")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
