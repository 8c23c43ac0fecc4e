"""`hgd/Weave-v0`: the paper's weaving task as a highway-env environment.

A two-lane single-direction road with stationary cars; the ego is a kinematic
bicycle driven by (steering angle, speed command). highway-env supplies the
environment skeleton and the viewer; the physics, events and observation are
computed here directly from the geometry, because highway-env's generic road
step and its pandas-based Kinematics observation are an order of magnitude too
slow for data collection (see benchmarks/bench_world.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ActionType
from highway_env.envs.common.observation import ObservationType

from hgd.errors import ConfigError
from hgd.world.config import LANES, WorldConfig, from_mapping
from hgd.world.geometry import ACT_DIM, OBS_DIM, bicycle_step, observe
from hgd.world.layout import Layout, Obstacle, random_layout


class EgoState(NamedTuple):
    """The ego's full kinematic state (world frame, see hgd.world.config)."""

    x: float
    y: float
    theta: float
    speed: float


class WeaveObservation(ObservationType):
    """The paper's seven features (see hgd.world.geometry.observe)."""

    def space(self) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)

    def observe(self) -> np.ndarray:
        return observe(np.asarray(self.env.state), self.env.layout)[0]


class WeaveAction(ActionType):
    """(steering angle in rad, speed command in m/s), clipped to the world's bounds.

    Out-of-range values are clipped to [-max_steering, max_steering] x [0, max_speed];
    a NaN or infinite action is a bug upstream and raises ValueError.
    """

    def space(self) -> spaces.Space:
        w = self.env.world
        return spaces.Box(
            np.array([-w.max_steering, 0.0], dtype=np.float32),
            np.array([w.max_steering, w.max_speed], dtype=np.float32),
            dtype=np.float32,
        )

    @property
    def vehicle_class(self) -> type:
        from highway_env.vehicle.kinematics import Vehicle

        return Vehicle

    def clip(self, action: Any) -> tuple[float, float]:
        try:
            steering, speed = (float(a) for a in np.asarray(action, dtype=np.float64).reshape(ACT_DIM))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be (steering, speed_command), got {action!r}") from exc
        if not (math.isfinite(steering) and math.isfinite(speed)):
            raise ValueError(f"action must be finite, got steering={steering}, speed_command={speed}")
        w = self.env.world
        return min(max(steering, -w.max_steering), w.max_steering), min(max(speed, 0.0), w.max_speed)

    def act(self, action: Any) -> None:  # highway-env hook; our env integrates the physics itself
        self.env.last_action = self.clip(action)


class WeaveEnv(AbstractEnv):
    """Weave between stationary cars without leaving the road.

    Construct with `world=WorldConfig(...)` (or a mapping of its fields); highway-env's
    own rendering settings go in `config`.

    reset(seed=s) draws a reproducible random layout; reset(options=...) accepts
      "ego": (x, y, theta, speed) or a mapping with those keys   -- an explicit start state
      "obstacles": [(x, lane), ...] or a Layout                  -- an explicit layout
      "lane": 0 | 1                                              -- start lane (else random)

    info holds this step's events: collision (ego box overlaps an obstacle; contact with the
    same obstacle resumed within collision_separation seconds is the same collision), off_road
    (centre of mass beyond the road edge), their *_start flags (counted once per entry),
    running counts, departure_time (s off road in total), distance (m this step) and
    travelled (m in total). Collisions and departures end the episode only if the world
    says so (terminate_on_collision / terminate_on_departure).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: dict | None = None,
        render_mode: str | None = None,
        world: WorldConfig | Mapping[str, Any] | None = None,
    ) -> None:
        config = dict(config or {})
        self.world: WorldConfig = from_mapping(WorldConfig, world if world is not None else config.pop("world", None), "world")
        self.layout = Layout([], self.world)
        self._x = self._y = self._theta = self._speed = 0.0
        self._scene_ready = False
        super().__init__(config, render_mode)
        self.metadata = {**self.metadata, "render_fps": self.world.policy_frequency}
        self.define_spaces()

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "simulation_frequency": 20,  # only used by highway-env's viewer; physics reads the world
                "policy_frequency": 10,
                "screen_width": 1000,
                "screen_height": 220,
                "centering_position": [0.3, 0.5],
                "scaling": 9.0,
            }
        )
        return config

    # -- spaces ---------------------------------------------------------------------
    def define_spaces(self) -> None:
        self.observation_type = WeaveObservation(self)
        self.action_type = WeaveAction(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    # -- state ----------------------------------------------------------------------
    @property
    def state(self) -> EgoState:
        return EgoState(self._x, self._y, self._theta, self._speed)

    # -- episode --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        # gymnasium.Env.reset seeds self.np_random; AbstractEnv.reset would rebuild spaces twice
        super(AbstractEnv, self).reset(seed=seed)
        self._options = dict(options or {})
        unknown = set(self._options) - {"ego", "obstacles", "lane"}
        if unknown:
            raise ConfigError(f"unknown reset option(s): {', '.join(sorted(unknown))} (known: ego, obstacles, lane)")
        self.time = 0.0
        self.steps = 0
        self.done = False
        self._reset()
        obs = self.observation_type.observe()
        info = self._info(obs)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _reset(self) -> None:
        options = self._options
        w = self.world
        obstacles = options.get("obstacles")
        if obstacles is None:
            self.layout = random_layout(w, self.np_random)
        elif isinstance(obstacles, Layout):
            self.layout = obstacles
        else:
            self.layout = Layout([ob if isinstance(ob, Obstacle) else Obstacle(float(ob[0]), int(ob[1])) for ob in obstacles], w)
        ego = options.get("ego")
        if ego is None:
            lane = options.get("lane")
            lane = int(self.np_random.integers(LANES)) if lane is None else int(lane)
            if lane not in range(LANES):
                raise ConfigError(f"reset option lane must be 0 or 1, got {lane}")
            ego = (w.ego_start_x, w.lane_center(lane), 0.0, w.initial_speed)
        elif isinstance(ego, Mapping):
            missing = {"x", "y", "theta", "speed"} - set(ego)
            if missing:
                raise ConfigError(f"reset option ego lacks {', '.join(sorted(missing))}")
            unknown = set(ego) - {"x", "y", "theta", "speed"}
            if unknown:
                raise ConfigError(f"reset option ego has unknown key(s) {', '.join(sorted(map(str, unknown)))}")
            ego = (ego["x"], ego["y"], ego["theta"], ego["speed"])
        try:
            x, y, theta, speed = (float(v) for v in ego)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"reset option ego must be (x, y, theta, speed), got {ego!r}") from exc
        if not all(math.isfinite(v) for v in (x, y, theta, speed)) or speed < 0:
            raise ConfigError(f"reset option ego must be finite with speed >= 0, got {ego}")
        self._x, self._y, self._theta, self._speed = x, y, theta, speed
        self.last_action = (0.0, speed)
        self.collisions = self.departures = 0
        self.departure_time = 0.0
        self.travelled = 0.0
        self._contact = self._touching()
        self._in_collision = self._contact >= 0
        self._last_touch = (self._contact, 0.0)  # (obstacle, time) of the latest contact
        self._off_road = abs(self._y) > w.half_width
        self._step_events = (self._in_collision, False, self._off_road, False, 0.0)
        self._scene_ready = False

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.action_type.act(action)
        self._simulate(self.last_action)
        self.time += self.world.dt
        self.steps += 1
        obs = self.observation_type.observe()
        reward = self._reward(self.last_action)
        terminated = self._is_terminated()
        truncated = self._is_truncated()
        info = self._info(obs)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _simulate(self, action: tuple[float, float] | None = None) -> None:
        w = self.world
        steering, command = action if action is not None else self.last_action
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
                if not self._in_collision and (touching != last or now - when > w.collision_separation):
                    collision_start = True
                    self.collisions += 1
                self._last_touch = (touching, now)
            self._in_collision = touching >= 0
            collision |= self._in_collision
            off = abs(y) > w.half_width
            if off:
                self.departure_time += h
                if not self._off_road:
                    departure_start = True
                    self.departures += 1
            self._off_road = off
        self.travelled += distance
        self._step_events = (collision, collision_start, self._off_road, departure_start, distance)

    def _touching(self) -> int:
        """Index of an obstacle the ego box overlaps, or -1 (Layout.overlapping)."""
        return self.layout.overlapping(self._x, self._y, self._theta)

    def _reward(self, action: Any) -> float:
        """Progress in metres, minus 10 per collision or departure begun (not used by imitation)."""
        _, collision_start, _, departure_start, distance = self._step_events
        return distance - 10.0 * (collision_start + departure_start)

    def _is_terminated(self) -> bool:
        w = self.world
        collision, _, off_road, _, _ = self._step_events
        return (
            self._x >= w.road_length - w.ego_length
            or abs(self._y) > w.half_width + w.offroad_limit
            or (w.terminate_on_collision and collision)
            or (w.terminate_on_departure and off_road)
        )

    def _is_truncated(self) -> bool:
        return self.time >= self.world.time_limit - 1e-9

    def _info(self, obs: np.ndarray, action: Any = None) -> dict:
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

    # -- rendering through highway-env's viewer --------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        self._sync_scene()
        if self.viewer is None and self.render_mode == "rgb_array":
            from highway_env.envs.common.graphics import EnvViewer

            self.viewer = EnvViewer(self)
            # highway-env draws nothing under SDL_VIDEODRIVER=dummy (the usual headless setting);
            # offscreen frames are drawn on plain surfaces and need no display
            self.viewer.enabled = True
        return super().render()

    def _sync_scene(self) -> None:
        """Mirror our state into highway-env objects for its viewer (screen y points down: y_he = -y)."""
        from highway_env.road.lane import LineType, StraightLane
        from highway_env.road.road import Road, RoadNetwork
        from highway_env.vehicle.kinematics import Vehicle
        from highway_env.vehicle.objects import Obstacle as HighwayObstacle

        w = self.world
        if not self._scene_ready:
            net = RoadNetwork()
            c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
            for lane, lines in ((0, (c, s)), (1, (n, c))):
                y_he = -w.lane_center(lane)
                net.add_lane("a", "b", StraightLane([0.0, y_he], [w.road_length, y_he], width=w.lane_width, line_types=lines))
            road = Road(network=net, np_random=self.np_random, record_history=False)
            for ob in self.layout.obstacles:
                obj = HighwayObstacle(road, [ob.x, -w.lane_center(ob.lane)])
                obj.LENGTH, obj.WIDTH = w.obstacle_length, w.obstacle_width
                road.objects.append(obj)
            ego = Vehicle(road, [self._x, -self._y], -self._theta, self._speed)
            ego.LENGTH, ego.WIDTH = w.ego_length, w.ego_width
            road.vehicles.append(ego)
            self.road = road
            self.controlled_vehicles = [ego]
            self._scene_ready = True
        ego = self.controlled_vehicles[0]
        ego.position = np.array([self._x, -self._y])
        ego.heading = -self._theta
        ego.speed = self._speed
        ego.action = {"steering": -self.last_action[0], "acceleration": 0.0}
        ego.crashed = self._in_collision
