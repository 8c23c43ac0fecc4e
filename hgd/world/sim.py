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
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from hgd.errors import ActionError, ConfigError, EpisodeError
from hgd.validate import from_mapping
from hgd.world.config import LANES, WorldConfig
from hgd.world.geometry import ACT_DIM, bicycle_step
from hgd.world.layout import Layout, Obstacle, random_layout, refuse_overlaps
from hgd.world.observation import observe

RESET_OPTIONS = ("ego", "obstacles", "lane", "allow_off_road")
EGO_KEYS = ("x", "y", "theta", "speed")
# the settings a Layout's queries read: a Layout handed to reset must share them with the world
LAYOUT_GEOMETRY = ("lane_width", "obstacle_length", "obstacle_width", "ego_length", "ego_width")


class EgoState(NamedTuple):
    """The ego's full kinematic state (world frame, see hgd.world.config)."""

    x: float
    y: float
    theta: float
    speed: float


class Snapshot(NamedTuple):
    """What a WeaveSim carries from one step to the next, its layout aside (WeaveSim.snapshot, resume)."""

    state: EgoState
    last_action: tuple[float, float]
    time: float
    steps: int
    collisions: int
    departures: int
    departure_time: float
    travelled: float
    in_collision: bool
    off_road: bool
    last_touch: tuple[int, float]  # (obstacle, time) of the latest contact
    step_events: tuple[bool, bool, bool, bool, float]  # the latest step's (collision, collision_start,
    # off_road, departure_start, distance)


def _is_number(value: Any) -> bool:
    """A real number (a bool is not one)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _two_numbers(action: Any) -> np.ndarray:
    """`action` as an array of ACT_DIM real numbers (any shape holding two), else ActionError."""
    refused = isinstance(action, (str, bytes)) or (
        isinstance(action, (tuple, list)) and any(isinstance(a, (bool, np.bool_, str, bytes)) for a in action))
    try:
        values = None if refused else np.asarray(action)
    except (TypeError, ValueError):  # a ragged sequence
        values = None
    if values is None or values.dtype.kind not in "iuf" or values.size != ACT_DIM:
        raise ActionError(f"action must be (steering, speed_command) as two real numbers, got {action!r:.80}")
    return values.reshape(ACT_DIM)


def seeded_generator(seed: int | None) -> np.random.Generator:
    """The generator gymnasium's Env.reset(seed=...) makes (gymnasium.utils.seeding.np_random):
    PCG64 over SeedSequence(seed); None draws fresh entropy from the operating system."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(checked_seed(seed))))


def checked_seed(seed: Any) -> int | None:
    """A reset seed as an int (None stays None); a bool, a non-integer or a negative one: ConfigError."""
    if seed is not None and (isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ConfigError(f"reset seed must be a non-negative integer or None, got {seed!r}")
    return None if seed is None else int(seed)


class WeaveSim:
    """Weave between stationary cars without leaving the road.

    Construct with `world=WorldConfig(...)` (or a mapping of its fields); call reset before
    the first step.

    reset(seed=s) draws a reproducible random layout (the generator is gymnasium's for seed s,
    so a WeaveSim and the env `hgd/Weave-v0` reset with the same seed drive the same road;
    reset() without a seed continues the generator); reset(options=...) accepts
      "ego": (x, y, theta, speed) or a mapping with those keys   -- an explicit start state
      "obstacles": [(x, lane), ...] or a Layout                  -- an explicit layout
      "lane": 0 | 1                                              -- start lane (else random; not with ego)
      "allow_off_road": True                                     -- let ego start beyond a road edge
    Every entry is checked and the offending one named (ConfigError): obstacles must not overlap
    and stand in lane 0 or 1; ego must lie on the road ([0, road_length] along it, within its
    edges unless allow_off_road, never past offroad_limit), head within [-pi, pi] and drive at
    most max_speed.

    step(action) executes (steering rad, speed command m/s), clipped to the world's bounds
    (see `clip`), for one policy step of `world.substeps` physics sub-steps. A step before the
    first reset, or after one that ended the episode (terminated or truncated), is refused
    (EpisodeError): an ended episode stays ended until reset.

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
        self._refusal: str | None = "step: call reset() before the first step"  # None: steps allowed

    # -- state ----------------------------------------------------------------------
    @property
    def state(self) -> EgoState:
        return EgoState(self._x, self._y, self._theta, self._speed)

    def observe(self) -> np.ndarray:
        """The observation of the current state (hgd.world.observation.observe), shape (7,)."""
        return observe(np.asarray(self.state), self.layout)[0]

    def clip(self, action: Any) -> tuple[float, float]:
        """(steering, speed command) clipped to [-max_steering, max_steering] x [0, max_speed].

        A NaN or infinite action, or one that is not two real numbers (bools and strings are not
        numbers), is a bug upstream: ActionError (a ValueError).
        """
        if type(action) in (tuple, list) and len(action) == ACT_DIM:  # the common case: no array built
            steering, speed = action
            if not (_is_number(steering) and _is_number(speed)):
                steering, speed = _two_numbers(action)
        else:
            steering, speed = _two_numbers(action)
        steering, speed = float(steering), float(speed)
        if not (math.isfinite(steering) and math.isfinite(speed)):
            raise ActionError(f"action must be finite, got steering={steering}, speed_command={speed}")
        w = self.world
        return min(max(steering, -w.max_steering), w.max_steering), min(max(speed, 0.0), w.max_speed)

    # -- episode --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obstacles, ego, lane = self._read_options(options)  # all of it checked before anything changes
        if seed is not None or self.np_random is None:
            self.np_random = seeded_generator(seed)
        self.time = 0.0
        self.steps = 0
        w = self.world
        self.layout = random_layout(w, self.np_random) if obstacles is None else obstacles
        if ego is None:  # the default start: a lane centre, straight, initial_speed
            lane = int(self.np_random.integers(LANES)) if lane is None else lane
            ego = (w.ego_start_x, w.lane_center(lane), 0.0, w.initial_speed)
        self._x, self._y, self._theta, self._speed = ego
        self.last_action = (0.0, self._speed)
        self.collisions = self.departures = 0
        self.departure_time = 0.0
        self.travelled = 0.0
        contact = self.layout.overlapping(self._x, self._y, self._theta)
        self.in_collision = contact >= 0
        self._last_touch = (contact, 0.0)
        self.off_road = abs(self._y) > w.half_width
        self._step_events = (self.in_collision, False, self.off_road, False, 0.0)
        self._refusal = None
        return self.observe(), self._info()

    def snapshot(self) -> Snapshot:
        """The episode's state now: `resume` continues it exactly (on the same layout)."""
        return Snapshot(self.state, self.last_action, self.time, self.steps, self.collisions, self.departures,
                        self.departure_time, self.travelled, self.in_collision, self.off_road, self._last_touch,
                        self._step_events)

    def resume(self, layout: Layout, snapshot: Snapshot) -> None:
        """Continue an episode from `snapshot` on `layout` (a Layout of this world): the next step is
        the one the episode's simulator would take (e.g. a drive begun by hgd.world.batch.BatchSim)."""
        for name in LAYOUT_GEOMETRY:
            if getattr(layout.config, name) != getattr(self.world, name):
                raise ConfigError(f"resume: the layout is of another world: its {name} is "
                                  f"{getattr(layout.config, name)}, this world's {getattr(self.world, name)}")
        self.layout = layout
        self._x, self._y, self._theta, self._speed = (float(v) for v in snapshot.state)
        self.last_action, self.time, self.steps = snapshot.last_action, snapshot.time, snapshot.steps
        self.collisions, self.departures = snapshot.collisions, snapshot.departures
        self.departure_time, self.travelled = snapshot.departure_time, snapshot.travelled
        self.in_collision, self.off_road = snapshot.in_collision, snapshot.off_road
        self._last_touch, self._step_events = snapshot.last_touch, snapshot.step_events
        self._refusal = None  # a snapshot is of an episode still running

    # -- reset options: every entry checked, the offending one named ----------------------
    def _read_options(self, options: Any) -> tuple[Layout | None, tuple[float, float, float, float] | None, int | None]:
        """(layout, ego start, start lane) the options ask for, None where they leave it to chance."""
        if options is None:
            options = {}
        if not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be a mapping with keys from {', '.join(RESET_OPTIONS)}, "
                              f"got {type(options).__name__}")
        unknown = [k for k in options if k not in RESET_OPTIONS]
        if unknown:
            raise ConfigError(f"unknown reset option(s): {', '.join(sorted(map(str, unknown)))} "
                              f"(known: {', '.join(RESET_OPTIONS)})")
        allow_off_road = options.get("allow_off_road", False)
        if not isinstance(allow_off_road, (bool, np.bool_)):
            raise ConfigError(f"reset option allow_off_road must be true or false, got {allow_off_road!r}")
        lane = options.get("lane")
        if lane is not None:
            if not _is_number(lane) or lane not in range(LANES):
                raise ConfigError(f"reset option lane must be 0 (left) or 1 (right), got {lane!r}")
            if options.get("ego") is not None:
                raise ConfigError("reset options ego and lane exclude each other: ego's y sets the start")
            lane = int(lane)
        return self._read_obstacles(options.get("obstacles")), self._read_ego(options.get("ego"), bool(allow_off_road)), lane

    def _read_obstacles(self, obstacles: Any) -> Layout | None:
        w = self.world
        if obstacles is None:
            return None
        if isinstance(obstacles, Layout):
            for name in LAYOUT_GEOMETRY:
                if getattr(obstacles.config, name) != getattr(w, name):
                    raise ConfigError(f"reset option obstacles is a Layout of another world: its {name} is "
                                      f"{getattr(obstacles.config, name)}, this world's {getattr(w, name)}")
            parsed = list(obstacles.obstacles)
        elif isinstance(obstacles, (str, bytes)) or not isinstance(obstacles, (Sequence, np.ndarray)):
            raise ConfigError(f"reset option obstacles must be a list of (x, lane) pairs or a Layout, got {obstacles!r:.80}")
        else:
            parsed = self._read_obstacle_list(obstacles)
        try:
            refuse_overlaps(parsed, w)
            return obstacles if isinstance(obstacles, Layout) else Layout(parsed, w)
        except ConfigError as exc:  # Layout and refuse_overlaps name the obstacles
            raise ConfigError(f"reset option {exc}") from None

    @staticmethod
    def _read_obstacle_list(obstacles: Sequence[Any] | np.ndarray) -> list[Obstacle]:
        parsed = []
        for i, ob in enumerate(obstacles):
            if isinstance(ob, Obstacle):
                x, lane = ob.x, ob.lane
            elif isinstance(ob, (str, bytes)) or not isinstance(ob, (Sequence, np.ndarray)) or np.ndim(ob) != 1 or len(ob) != 2:
                raise ConfigError(f"reset option obstacles[{i}] must be a pair (x, lane), got {ob!r}")
            else:
                x, lane = ob
            if not _is_number(x) or not math.isfinite(x):
                raise ConfigError(f"reset option obstacles[{i}]: x must be a finite number, got {x!r}")
            if not _is_number(lane) or lane not in range(LANES):  # a fractional lane is refused, not truncated
                raise ConfigError(f"reset option obstacles[{i}]: lane must be 0 (left) or 1 (right), got {lane!r}")
            parsed.append(ob if isinstance(ob, Obstacle) else Obstacle(float(x), int(lane)))
        return parsed

    def _read_ego(self, ego: Any, allow_off_road: bool) -> tuple[float, float, float, float] | None:
        """An explicit start state, refused where no car can be: faster than max_speed, beyond the
        road's ends, gone past the off-road limit, heading outside [-pi, pi]; off the road (beyond
        an edge, within offroad_limit) only with allow_off_road."""
        if ego is None:
            return None
        if isinstance(ego, Mapping):
            missing = set(EGO_KEYS) - set(ego)
            if missing:
                raise ConfigError(f"reset option ego lacks {', '.join(sorted(missing))}")
            unknown = set(ego) - set(EGO_KEYS)
            if unknown:
                raise ConfigError(f"reset option ego has unknown key(s) {', '.join(sorted(map(str, unknown)))}")
            values = tuple(ego[k] for k in EGO_KEYS)
        elif isinstance(ego, (str, bytes)) or not isinstance(ego, (Sequence, np.ndarray)) or np.ndim(ego) != 1 or len(ego) != 4:
            raise ConfigError(f"reset option ego must be (x, y, theta, speed), got {ego!r}")
        else:
            values = tuple(ego)
        for name, v in zip(EGO_KEYS, values):
            if not _is_number(v) or not math.isfinite(v):
                raise ConfigError(f"reset option ego.{name} must be a finite number, got {v!r}")
        x, y, theta, speed = (float(v) for v in values)
        w = self.world
        if not 0.0 <= x <= w.road_length:
            raise ConfigError(f"reset option ego.x must lie on the road, in [0, env.road_length = {w.road_length:g}], got {x}")
        if not -math.pi <= theta <= math.pi:
            raise ConfigError(f"reset option ego.theta must be a heading in [-pi, pi] rad, got {theta}")
        if not 0.0 <= speed <= w.max_speed:
            raise ConfigError(f"reset option ego.speed must lie in [0, env.max_speed = {w.max_speed:g}], got {speed}")
        if abs(y) > w.half_width + w.offroad_limit:
            raise ConfigError(f"reset option ego.y {y} is more than env.offroad_limit = {w.offroad_limit:g} m beyond the "
                              f"road edge (|y| = {w.half_width:g}): the car would be gone before it starts")
        if abs(y) > w.half_width and not allow_off_road:
            raise ConfigError(f"reset option ego.y {y} starts off the road (beyond |y| = {w.half_width:g}): "
                              "pass the option allow_off_road=True to start there on purpose")
        return x, y, theta, speed

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._refusal is not None:
            raise EpisodeError(self._refusal)
        self.last_action = self.clip(action)
        self._simulate(self.last_action)
        self.time += self.world.dt
        self.steps += 1
        reason = self.end_reason()
        terminated, truncated = reason is not None and reason != "time limit", self._truncated()
        if reason is not None:
            self._refusal = f"step: the episode has ended ({reason}); call reset() before the next step"
        return self.observe(), self._reward(), terminated, truncated, self._info()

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

    def end_reason(self) -> str | None:
        """Why the episode ends after the latest step, the first that holds: "end of road",
        "off road" (beyond offroad_limit), "collision" or "departure" (with terminate_on_...),
        "time limit" (truncated); None while it goes on."""
        w = self.world
        collision, _, off_road, _, _ = self._step_events
        if self._x >= w.road_length - w.ego_length:
            return "end of road"
        if abs(self._y) > w.half_width + w.offroad_limit:
            return "off road"
        if w.terminate_on_collision and collision:
            return "collision"
        if w.terminate_on_departure and off_road:
            return "departure"
        return "time limit" if self._truncated() else None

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
