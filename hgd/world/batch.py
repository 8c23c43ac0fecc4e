"""Many drives stepped together: WeaveSim's physics, events and observation as numpy arrays.

BatchSim holds N episodes, each on its own road (a Layout) from its own start, and steps every
running one at once. Every rule is WeaveSim's, and so is every number, bit for bit: the same
bicycle arithmetic in the same order (hgd.world.geometry.bicycle_motion; the slip angle with
math's tan and atan, as numpy's vectorised float64 tan and arctan may differ in the last bit,
while its sin and cos do not, see tests/test_batch.py), Python's min/max semantics for every
clip (np.where, so a -0.0 stays where Python keeps it), the same box-overlap test on the same
candidates (hgd.world.layout.Layout.overlapping: obstacles within `reach` of x, the first by x
that overlaps), the same collision-separation, departure and ending rules, and the same
observation (hgd.world.observation.observe_each).

All episodes start at time 0 and step together, so one clock serves them all; an episode that
ends (end of road, gone off the road, a terminating collision or departure, the time limit)
stops stepping, and the caller may stop one earlier (`stop`, e.g. at a step cap). Costs grow
with N times the longest road's obstacle count per step (comparisons against padded rows).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from hgd.errors import ActionError, ConfigError, EpisodeError
from hgd.validate import from_mapping
from hgd.world.config import LANES, WorldConfig
from hgd.world.geometry import ACT_DIM, bicycle_motion, ego_boxes_overlap, slip_angles
from hgd.world.layout import Layout
from hgd.world.observation import observe_each
from hgd.world.sim import EgoState, Snapshot, WeaveSim


class BatchStep(NamedTuple):
    """One step of the running episodes `index` (rows aligned with it): WeaveSim.step's info."""

    index: np.ndarray  # (n,) the episodes stepped
    executed: np.ndarray  # (n, 2) the clipped actions (WeaveSim.last_action)
    collision: np.ndarray  # (n,) bool, as info["collision"]
    collision_start: np.ndarray
    off_road: np.ndarray
    departure_start: np.ndarray
    distance: np.ndarray  # (n,) float64 metres this step
    ended: np.ndarray  # (n,) bool: the episode ended at this step (terminated or truncated)
    terminated: np.ndarray  # (n,) bool: WeaveSim.step's terminated (the road's end, off road, ...)
    truncated: np.ndarray  # (n,) bool: WeaveSim.step's truncated (the time limit)


def _max(a: Any, b: Any) -> np.ndarray:
    """Python's max(a, b): b if b > a, else a."""
    return np.where(b > a, b, a)


def _min(a: Any, b: Any) -> np.ndarray:
    """Python's min(a, b): b if b < a, else a."""
    return np.where(b < a, b, a)


def _padded(rows: Sequence[Sequence[float]], fill: float) -> np.ndarray:
    """(N, K) float64 of the rows, padded on the right with `fill` (K >= 1)."""
    out = np.full((len(rows), max(1, *(len(r) for r in rows))), fill)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


class BatchSim:
    """N WeaveSim episodes at once (module docstring). reset, then step until `running` is empty."""

    def __init__(self, world: WorldConfig | Mapping[str, Any] | None = None) -> None:
        self.world: WorldConfig = from_mapping(WorldConfig, world, "world")
        self.time = 0.0
        self.steps = 0
        self.active = np.zeros(0, dtype=bool)

    def reset(self, layouts: Sequence[Layout | Sequence[Any]], starts: Sequence[Sequence[float]],
              allow_off_road: bool | Sequence[bool] = False) -> None:
        """Episode i drives layouts[i] from starts[i] = (x, y, theta, speed), each checked as
        WeaveSim.reset(options={"obstacles": ..., "ego": ..., "allow_off_road": ...}) checks it."""
        if isinstance(allow_off_road, (bool, np.bool_)):
            allow_off_road = [bool(allow_off_road)] * len(layouts)
        if not len(layouts) == len(starts) == len(allow_off_road) or not len(layouts):
            raise ConfigError(f"BatchSim.reset needs one start and one allow_off_road per layout (at least one), got "
                              f"{len(layouts)} layouts, {len(starts)} starts, {len(allow_off_road)} allow_off_road")
        sim, roads, poses = WeaveSim(world=self.world), [], []
        for i, (layout, start, off) in enumerate(zip(layouts, starts, allow_off_road)):
            options: dict[str, Any] = {"obstacles": layout, "ego": start}
            if off:
                options["allow_off_road"] = True
            try:
                sim.reset(seed=0, options=options)
            except ConfigError as exc:
                raise ConfigError(f"episode {i}: {exc}") from None
            roads.append(sim.layout)
            poses.append(sim.state)
        n, w = len(roads), self.world
        self.layouts: tuple[Layout, ...] = tuple(roads)
        self._xs = _padded([r.xs for r in roads], np.nan)  # NaN: never a candidate
        self._ys = _padded([r.ys for r in roads], np.nan)
        self._reach = roads[0].reach  # the world's, shared by every Layout of it
        self._lanes = [(_padded([r.lane_xs[k] for r in roads], np.inf),
                        np.array([len(r.lane_xs[k]) for r in roads])) for k in range(LANES)]
        self.x, self.y, self.theta, self.speed = (np.array(v, dtype=np.float64) for v in zip(*poses))
        self.last_action = np.stack([np.zeros(n), self.speed], axis=1)
        self.time, self.steps = 0.0, 0
        self.active = np.ones(n, dtype=bool)
        self.collisions = np.zeros(n, dtype=np.int64)
        self.departures = np.zeros(n, dtype=np.int64)
        self.departure_time = np.zeros(n)
        self.travelled = np.zeros(n)
        contact = self._touching(self._xs, self._ys, self.x, self.y, self.theta)
        self.in_collision = contact >= 0
        self._last_obstacle, self._last_time = contact, np.zeros(n)
        self.off_road = np.abs(self.y) > w.half_width
        # the latest step's (collision, collision_start, off_road, departure_start, distance), as WeaveSim's
        self._events = (self.in_collision.copy(), np.zeros(n, dtype=bool), self.off_road.copy(), np.zeros(n, dtype=bool),
                        np.zeros(n))

    # -- the running episodes -----------------------------------------------------------
    def running(self) -> np.ndarray:
        """Indices of the episodes still stepping, in order."""
        return np.flatnonzero(self.active)

    def stop(self, index: np.ndarray) -> None:
        """Stop these episodes (they take no further step)."""
        self.active[index] = False

    def snapshot(self, j: int) -> Snapshot:
        """Episode j's state now, for WeaveSim.resume (on self.layouts[j]) to continue it alone."""
        events = tuple(e[j].item() for e in self._events)
        return Snapshot(EgoState(*(float(v[j]) for v in (self.x, self.y, self.theta, self.speed))),
                        (float(self.last_action[j, 0]), float(self.last_action[j, 1])), self.time, self.steps,
                        int(self.collisions[j]), int(self.departures[j]), float(self.departure_time[j]),
                        float(self.travelled[j]), bool(self.in_collision[j]), bool(self.off_road[j]),
                        (int(self._last_obstacle[j]), float(self._last_time[j])), events)  # type: ignore[arg-type]

    def states(self) -> np.ndarray:
        """(n, 4) float64 (x, y, theta, speed) of the running episodes."""
        i = self.running()
        return np.stack([self.x[i], self.y[i], self.theta[i], self.speed[i]], axis=1)

    def observe(self, states: np.ndarray | None = None) -> np.ndarray:
        """(n, 7) float32 observations of the running episodes (WeaveSim.observe of each); states:
        their `states()`, if at hand."""
        i = self.running()
        states = self.states() if states is None else states
        return observe_each(states, [(xs[i], sizes[i]) for xs, sizes in self._lanes], self.world)

    def clip(self, actions: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(steering, speed command) arrays of n actions, clipped as WeaveSim.clip clips one."""
        try:
            a = np.asarray(actions)
            if a.dtype.kind not in "iuf":  # bools and strings are not numbers (WeaveSim.clip)
                raise TypeError(f"dtype {a.dtype}")
            a = a.astype(np.float64).reshape(n, ACT_DIM)
        except (TypeError, ValueError) as exc:
            raise ActionError(f"actions must be {n} pairs (steering, speed_command) of real numbers, got "
                              f"{actions!r:.80}") from exc
        if not np.isfinite(a).all():
            row = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ActionError(f"action must be finite, got steering={a[row, 0]}, speed_command={a[row, 1]} "
                             f"(running episode {row})")
        w = self.world
        return _min(_max(a[:, 0], -w.max_steering), w.max_steering), _min(_max(a[:, 1], 0.0), w.max_speed)

    def _touching(self, xs: np.ndarray, ys: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Layout.overlapping for each row of the episodes whose obstacle rows are xs, ys: the first
        obstacle (by x) the ego box overlaps, or -1."""
        near = (xs >= (x - self._reach)[:, None]) & (xs <= (x + self._reach)[:, None])  # Layout.indices_near
        r, k = np.nonzero(near)
        out = np.full(x.shape[0], -1)
        if r.size:
            hit = ego_boxes_overlap(x[r], y[r], theta[r], xs[r, k], ys[r, k], self.world)
            r, k = r[hit], k[hit]
            first = np.ones(r.size, dtype=bool)  # r ascending, k ascending within a row
            first[1:] = r[1:] != r[:-1]
            out[r[first]] = k[first]
        return out

    # -- a step ---------------------------------------------------------------------------
    def step(self, actions: Any) -> BatchStep:
        """Execute one action per running episode (rows in `running` order), world.substeps physics
        sub-steps each, as WeaveSim.step; the episodes that end stop."""
        i = self.running()
        if i.size == 0:
            raise EpisodeError("BatchSim.step: no episode is running (every one has ended, or none was reset)")
        steering, command = self.clip(actions, i.size)
        self.last_action[i, 0], self.last_action[i, 1] = steering, command
        events = self._simulate(i, steering, command)
        self.time += self.world.dt
        self.steps += 1
        for stored, value in zip(self._events, events):
            stored[i] = value
        terminated, truncated = self._ended(i, events[0], events[2])
        ended = terminated | truncated
        self.active[i[ended]] = False
        return BatchStep(i, self.last_action[i], *events, ended, terminated, truncated)

    def _simulate(self, i: np.ndarray, steering: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, ...]:
        """WeaveSim._simulate for the episodes i: (collision, collision_start, off_road, departure_start, distance)."""
        w = self.world
        h = w.dt / w.substeps
        beta = slip_angles(steering, w)
        x, y, theta, speed = self.x[i], self.y[i], self.theta[i], self.speed[i]
        in_collision, off_road = self.in_collision[i], self.off_road[i]
        last, when, departure_time = self._last_obstacle[i], self._last_time[i], self.departure_time[i]
        collision = np.zeros(i.size, dtype=bool)
        collision_start, departure_start = collision.copy(), collision.copy()
        collisions, departures = np.zeros(i.size, dtype=np.int64), np.zeros(i.size, dtype=np.int64)
        distance = np.zeros(i.size)
        xs, ys = self._xs[i], self._ys[i]
        for k in range(1, w.substeps + 1):
            accel = _min(_max(w.speed_gain * (command - speed), -w.max_deceleration), w.max_acceleration)
            distance += speed * h
            x, y, theta = bicycle_motion(x, y, theta, speed, beta, h, w.rear_axle, np)
            speed = _max(0.0, speed + accel * h)
            touching = self._touching(xs, ys, x, y, theta)
            touch = touching >= 0
            now = self.time + k * h
            # grazing along a car flickers in and out of contact: that is one collision
            begun = touch & ~in_collision & ((touching != last) | (now - when > w.collision_separation))
            collision_start |= begun
            collisions += begun
            last, when = np.where(touch, touching, last), np.where(touch, now, when)
            in_collision = touch
            collision |= touch
            off = np.abs(y) > w.half_width
            departure_time += h * off  # + 0.0 leaves a time (>= 0) bit for bit as it is
            left = off & ~off_road
            departure_start |= left
            departures += left
            off_road = off
        self.x[i], self.y[i], self.theta[i], self.speed[i] = x, y, theta, speed
        self.in_collision[i], self.off_road[i] = in_collision, off_road
        self._last_obstacle[i], self._last_time[i], self.departure_time[i] = last, when, departure_time
        self.travelled[i] += distance
        self.collisions[i] += collisions
        self.departures[i] += departures
        return collision, collision_start, off_road, departure_start, distance

    def _ended(self, i: np.ndarray, collision: np.ndarray, off_road: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """WeaveSim's (terminated, truncated) after this step, for the episodes i."""
        w = self.world
        ended = (self.x[i] >= w.road_length - w.ego_length) | (np.abs(self.y[i]) > w.half_width + w.offroad_limit)
        if w.terminate_on_collision:
            ended |= collision
        if w.terminate_on_departure:
            ended |= off_road
        return ended, np.full(ended.shape, self.time >= w.time_limit - 1e-9)
