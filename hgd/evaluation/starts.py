"""The paper's set S of conservative initialisations, and the test drives' random starts in it.

S (paper Sec. IV-C) on a layout: |y| <= y_range (eval.start_set.y_range, by default the car's body on the
road: half its width inside either edge), |theta| <= eval.start_set.heading_deg,
speed in [eval.start_set.speed_min, eval.start_set.speed_max], the nearer leading gap (the observation's
d_left, d_right) in [0, eval.start_set.obstacle_distance), not overlapping an obstacle (see
hgd.evaluation.safety for why the paper's max(d_l, d_r) is read as the nearer gap).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hgd.algorithms.rollout import Episode, derive_seed
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.experts.scripted import ScriptedExpert
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout, random_layout
from hgd.world.observation import observe
from hgd.world.sim import WeaveSim

Pose = tuple[float, float, float, float]
START_STREAM = 1  # a layout's random start is drawn from SeedSequence([road_seed, START_STREAM])


def y_range(world: WorldConfig, config: EvalConfig) -> float:
    """S's |y| bound (m): eval.start_set.y_range, or where unset (None) the road's: the car's body on the
    road, half_width - ego_width / 2."""
    return world.half_width - world.ego_width / 2 if config.start_set.y_range is None else float(config.start_set.y_range)


def check_start_set(world: WorldConfig, config: EvalConfig) -> None:
    """ConfigError naming the keys unless S holds states a reset accepts and that exist on the world's roads:
    |y| within y_range keeps the car's body on the road, the speeds at most env.max_speed, an obstacle to start
    near (S requires one within eval.start_set.obstacle_distance ahead), and the start region
    [env.ego_start_x, env.first_obstacle_x + env.obstacle_spacing] not empty (EvalConfig's own ranges keep the
    heading and speed intervals non-empty)."""
    body = world.half_width - world.ego_width / 2
    if y_range(world, config) > body + 1e-12:
        raise ConfigError(f"eval.start_set.y_range {config.start_set.y_range} puts the car off the road: its body stays on "
                          f"it for |y| <= {body:g} m (env.lane_width {world.lane_width}, env.ego_width {world.ego_width}); "
                          "leave it unset (null) to follow the road")
    if config.start_set.speed_max > world.max_speed:
        raise ConfigError(f"eval.start_set.speed_max {config.start_set.speed_max} exceeds env.max_speed {world.max_speed}")
    if world.first_obstacle_x > world.road_length - world.end_clearance:
        raise ConfigError(f"S is empty: it needs an obstacle within eval.start_set.obstacle_distance ahead, and the "
                          f"roads have none (env.first_obstacle_x {world.first_obstacle_x} lies beyond env.road_length "
                          f"{world.road_length} - env.end_clearance {world.end_clearance})")
    if world.ego_start_x > world.first_obstacle_x + world.obstacle_spacing:
        raise ConfigError(f"S's start region is empty: env.ego_start_x {world.ego_start_x} lies beyond "
                          f"env.first_obstacle_x + env.obstacle_spacing = {world.first_obstacle_x + world.obstacle_spacing}")


def in_s(states: np.ndarray, layout: Layout, config: EvalConfig) -> np.ndarray:
    """Membership of states (B, 4) in S on `layout` (module docstring), as (B,) bools."""
    states = np.asarray(states, dtype=np.float64).reshape(-1, 4)
    obs = observe(states, layout)
    nearest = np.minimum(obs[:, 5], obs[:, 6]).astype(np.float64)
    ok = (
        (np.abs(states[:, 1]) <= y_range(layout.config, config))
        & (np.abs(states[:, 2]) <= math.radians(config.start_set.heading_deg))
        & (states[:, 3] >= config.start_set.speed_min)
        & (states[:, 3] <= config.start_set.speed_max)
        & (nearest >= 0.0)
        & (nearest < config.start_set.obstacle_distance)
    )
    # the box test is scalar; only the few states that passed the cheap tests reach it
    for i in np.flatnonzero(ok):
        if layout.overlapping(*states[i, :3]) >= 0:
            ok[i] = False
    return ok


def random_start(world: WorldConfig, layout: Layout, road_seed: int, config: EvalConfig) -> Pose:
    """An initialisation in S (hgd.evaluation.safety.in_s) near the start of the road that the
    expert can recover from, a pure function of (road_seed, world, eval settings): with rng =
    default_rng(SeedSequence([road_seed, START_STREAM])), batches of 64 candidates uniform on x in
    [ego_start_x, first_obstacle_x + obstacle_spacing] (behind one of the first obstacles, so the
    drive covers nearly the whole road), |y| <= y_range, |theta| <= start_set.heading_deg, speed
    in [start_set.speed_min, start_set.speed_max]; the first candidate in S that `recoverable` accepts is
    taken. S holds states a car length behind a stationary car at 4-5 m/s, from which no driver
    can avoid a collision or must stop for good; a test drive from there measures the start, not
    the policy, so those starts are left out (eval.start_set.check_s = 0 keeps every state of S)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(road_seed), START_STREAM]))
    heading, lateral = math.radians(config.start_set.heading_deg), y_range(world, config)
    for _ in range(1000):
        states = np.column_stack([
            rng.uniform(world.ego_start_x, world.first_obstacle_x + world.obstacle_spacing, 64),
            rng.uniform(-lateral, lateral, 64),
            rng.uniform(-heading, heading, 64),
            rng.uniform(config.start_set.speed_min, config.start_set.speed_max, 64),
        ])
        for k in np.flatnonzero(in_s(states, layout, config)):
            start = tuple(float(v) for v in states[k])
            if recoverable(world, layout, start, config):  # type: ignore[arg-type]
                return start  # type: ignore[return-value]
    raise DataError(f"no start in S that the expert recovers from found near the start of road {road_seed}")


def recoverable(world: WorldConfig, layout: Layout, start: Pose, config: EvalConfig) -> bool:
    """The scripted expert pi_H (default settings, full authority, no human imperfections: the
    same test starts for every expert preset) drives config.start_set.check_s seconds from `start`
    without a collision, a road departure or a stall (speed < start_set.stall_speed for start_set.stall_time_s)."""
    if config.start_set.check_s <= 0:
        return True
    sim, expert = WeaveSim(world=world), ScriptedExpert(world)
    sim.reset(seed=0, options={"obstacles": layout, "ego": start})
    slow = 0.0
    for _ in range(int(round(config.start_set.check_s / world.dt))):
        _, _, terminated, truncated, info = sim.step(expert.act(sim.state, sim.layout))
        if info["collisions"] or info["departures"]:
            return False
        slow = slow + world.dt if sim.state.speed < config.start_set.stall_speed else 0.0
        if slow >= config.start_set.stall_time_s - 1e-9:
            return False
        if terminated or truncated:
            break
    return True


class RandomStarts(Sequence):
    """Training roads with random starts, drawn as collect reaches them: item j is road
    derive_seed(seed, epoch, j) (the road collect's random-road mode would draw) started from
    random_start on it. Its length only bounds the collection; the label and step budgets end it."""

    def __init__(self, world: WorldConfig, config: EvalConfig, seed: int, epoch: int, bound: int = 10**6) -> None:
        self.world, self.config, self.seed, self.epoch, self.bound = world, config, int(seed), int(epoch), bound

    def __len__(self) -> int:
        return self.bound

    def __getitem__(self, j: int):  # type: ignore[override]
        if not 0 <= j < self.bound:
            raise IndexError(j)
        road_seed = derive_seed(self.seed, self.epoch, j)
        layout = random_layout(self.world, np.random.default_rng(road_seed))
        return Episode(layout, random_start(self.world, layout, road_seed, self.config), road_seed, None)
