"""The weaving task's simulator: physics, events, observation and RNG, in plain numpy.

A two-lane single-direction road with stationary cars; the ego is a kinematic bicycle
driven by (steering angle, speed command). Everything is computed here directly from
the geometry (highway-env's generic road step and its pandas-based observation are an
order of magnitude too slow for data collection, see benchmarks/bench_world.py), and
nothing here imports gymnasium or highway-env: the rollout loop and the evaluation
drive a WeaveSim, and the gymnasium env `hgd/Weave-v0` (hgd.world.env.WeaveEnv) wraps
one for the gymnasium API and highway-env's viewer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from hgd.errors import ConfigError
from hgd.world.config import LANES, WorldConfig, from_mapping
from hgd.world.geometry import ACT_DIM, bicycle_step
from hgd.world.layout import Layout, Obstacle, random_layout
from hgd.world.observation import observe

RESET_OPTIONS = ("ego", "obstacles", "lane")
EGO_KEYS = ("x", "y", "theta", "speed")


class EgoState(NamedTuple):
    """The ego's full kinematic state (world frame, see hgd.world.config)."""

    x: float
    y: float
    theta: float
    speed: float


def seeded_generator(seed: int | None) -> np.random.Generator:
    """The generator gymnasium's Env.reset(seed=...) makes (gymnasium.utils.seeding.np_random):
    PCG64 over SeedSequence(seed); None draws fresh entropy from the operating system."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ConfigError(f"seed must be a non-negative integer or None, got {seed!r}")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(None if seed is None else int(seed))))


class WeaveSim:
    """Weave between stationary cars without leaving the road.

    Construct with `world=WorldConfig(...)` (or a mapping of its fields); call reset before
    the first step.

    reset(seed=s) draws a reproducible random layout (the generator is gymnasium's for seed s,
    so a WeaveSim and the env `hgd/Weave-v0` reset with the same seed drive the same road;
    reset() without a seed continues the generator); reset(options=...) accepts
      "ego": (x, y, theta, speed) or a mapping with those keys   -- an explicit start state
      "obstacles": [(x, lane), ...] or a Layout                  -- an explicit layout
      "lane": 0 | 1                                              -- start lane (else random)

    step(action) executes (steering rad, speed command m/s), clipped to the world's bounds
    (see `clip`), for one policy step of `world.substeps` physics sub-steps.

    info holds this step's events: collision (ego box overlaps an obstacle; contact with the
    same obstacle resumed within collision_separation seconds is the same collision), off_road
    (centre of mass beyond the road edge), their *_start flags (counted once per entry),
    running counts, departure_time (s off road in total), distance (m this step) and
    travelled (m in total). Collisions and departures end the episode only if the world
    says so (terminate_on_collision / terminate_on_departure).
    """

    def __init__(self, world: WorldConfig | Mapping[str, Any] | None = None) -> None:
        self.world: WorldConfig = from_mapping(WorldConfig, world, "world")
        self.np_random: np.random.Generator | None = None  # made by the first reset
        self.layout = Layout([], self.world)
        self._x = self._y = self._theta = self._speed = 0.0
        self.last_action: tuple[float, float] = (0.0, 0.0)
        self.time = 0.0
        self.steps = 0
        self.collisions = self.departures = 0
        self.departure_time = 0.0
        self.travelled = 0.0
        self.in_collision = False  # the ego box overlaps an obstacle now
        self.off_road = False  # the centre of mass is beyond the road edge now
        self._last_touch = (-1, 0.0)  # (obstacle, time) of the latest contact
        self._step_events = (False, False, False, False, 0.0)

    # -- state ----------------------------------------------------------------------
    @property
    def state(self) -> EgoState:
        return EgoState(self._x, self._y, self._theta, self._speed)

    def observe(self) -> np.ndarray:
        """The observation of the current state (hgd.world.observation.observe), shape (7,)."""
        return observe(np.asarray(self.state), self.layout)[0]

    def clip(self, action: Any) -> tuple[float, float]:
        """(steering, speed command) clipped to [-max_steering, max_steering] x [0, max_speed].

        A NaN or infinite action, or one that is not two numbers, is a bug upstream: ValueError.
        """
        try:
            steering, speed = (float(a) for a in np.asarray(action, dtype=np.float64).reshape(ACT_DIM))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be (steering, speed_command), got {action!r}") from exc
        if not (math.isfinite(steering) and math.isfinite(speed)):
            raise ValueError(f"action must be finite, got steering={steering}, speed_command={speed}")
        w = self.world
        return min(max(steering, -w.max_steering), w.max_steering), min(max(speed, 0.0), w.max_speed)

    # -- episode --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None or self.np_random is None:
            self.np_random = seeded_generator(seed)
        options = dict(options or {})
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ConfigError(f"unknown reset option(s): {', '.join(sorted(unknown))} (known: {', '.join(RESET_OPTIONS)})")
        self.time = 0.0
        self.steps = 0
        w = self.world
        obstacles = options.get("obstacles")
        if obstacles is None:
            self.layout = random_layout(w, self.np_random)
        elif isinstance(obstacles, Layout):
            self.layout = obstacles
        else:
            self.layout = Layout([ob if isinstance(ob, Obstacle) else Obstacle(float(ob[0]), int(ob[1])) for ob in obstacles], w)
        self._x, self._y, self._theta, self._speed = self._start(options)
        self.last_action = (0.0, self._speed)
        self.collisions = self.departures = 0
        self.departure_time = 0.0
        self.travelled = 0.0
        contact = self.layout.overlapping(self._x, self._y, self._theta)
        self.in_collision = contact >= 0
        self._last_touch = (contact, 0.0)
        self.off_road = abs(self._y) > w.half_width
        self._step_events = (self.in_collision, False, self.off_road, False, 0.0)
        return self.observe(), self._info()

    def _start(self, options: Mapping[str, Any]) -> tuple[float, float, float, float]:
        """The start state the options ask for (the default: a lane centre, straight, initial_speed)."""
        w = self.world
        ego = options.get("ego")
        if ego is None:
            lane = options.get("lane")
            lane = int(self.np_random.integers(LANES)) if lane is None else int(lane)  # type: ignore[union-attr]
            if lane not in range(LANES):
                raise ConfigError(f"reset option lane must be 0 or 1, got {lane}")
            ego = (w.ego_start_x, w.lane_center(lane), 0.0, w.initial_speed)
        elif isinstance(ego, Mapping):
            missing = set(EGO_KEYS) - set(ego)
            if missing:
                raise ConfigError(f"reset option ego lacks {', '.join(sorted(missing))}")
            unknown = set(ego) - set(EGO_KEYS)
            if unknown:
                raise ConfigError(f"reset option ego has unknown key(s) {', '.join(sorted(map(str, unknown)))}")
            ego = tuple(ego[k] for k in EGO_KEYS)
        try:
            x, y, theta, speed = (float(v) for v in ego)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"reset option ego must be (x, y, theta, speed), got {ego!r}") from exc
        if not all(math.isfinite(v) for v in (x, y, theta, speed)) or speed < 0:
            raise ConfigError(f"reset option ego must be finite with speed >= 0, got {ego}")
        return x, y, theta, speed

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.last_action = self.clip(action)
        self._simulate(self.last_action)
        self.time += self.world.dt
        self.steps += 1
        return self.observe(), self._reward(), self._terminated(), self._truncated(), self._info()

    def _simulate(self, action: tuple[float, float]) -> None:
        w = self.world
        steering, command = action
        h = w.dt / w.substeps
        x, y, theta, speed = self._x, self._y, self._theta, self._speed
        overlapping = self.layout.overlapping
        collision = collision_start = departure_start = False
        distance = 0.0
        for k in range(1, w.substeps + 1):
            accel = min(max(w.speed_gain * (command - speed), -w.max_deceleration), w.max_acceleration)
            distance += speed * h
            x, y, theta, speed = bicycle_step(x, y, theta, speed, steering, accel, h, w)
            self._x, self._y, self._theta, self._speed = x, y, theta, speed
            touching = overlapping(x, y, theta)
            if touching >= 0:
                now = self.time + k * h
                last, when = self._last_touch
                # grazing along a car flickers in and out of contact: that is one collision
                if not self.in_collision and (touching != last or now - when > w.collision_separation):
                    collision_start = True
                    self.collisions += 1
                self._last_touch = (touching, now)
            self.in_collision = touching >= 0
            collision |= self.in_collision
            off = abs(y) > w.half_width
            if off:
                self.departure_time += h
                if not self.off_road:
                    departure_start = True
                    self.departures += 1
            self.off_road = off
        self.travelled += distance
        self._step_events = (collision, collision_start, self.off_road, departure_start, distance)

    def _reward(self) -> float:
        """Progress in metres, minus 10 per collision or departure begun (not used by imitation)."""
        _, collision_start, _, departure_start, distance = self._step_events
        return distance - 10.0 * (collision_start + departure_start)

    def _terminated(self) -> bool:
        w = self.world
        collision, _, off_road, _, _ = self._step_events
        return (
            self._x >= w.road_length - w.ego_length
            or abs(self._y) > w.half_width + w.offroad_limit
            or (w.terminate_on_collision and collision)
            or (w.terminate_on_departure and off_road)
        )

    def _truncated(self) -> bool:
        return self.time >= self.world.time_limit - 1e-9

    def _info(self) -> dict:
        collision, collision_start, off_road, departure_start, distance = self._step_events
        return {
            "collision": collision,
            "collision_start": collision_start,
            "off_road": off_road,
            "departure_start": departure_start,
            "collisions": self.collisions,
            "departures": self.departures,
            "departure_time": self.departure_time,
            "distance": distance,
            "travelled": self.travelled,
        }
