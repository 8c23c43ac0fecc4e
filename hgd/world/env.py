"""`hgd/Weave-v0`: the paper's weaving task as a highway-env environment.

A thin gymnasium/highway-env face on hgd.world.sim.WeaveSim, which holds the physics,
events, observation, reset options and RNG: highway-env supplies the environment
skeleton and the viewer. The env's generator (gymnasium's np_random, seeded by
reset(seed=...)) is the sim's, so the env and a bare WeaveSim reset with the same seed
drive the same road bit for bit. Code that needs no gymnasium API and no viewer (the
rollout loop, the evaluation) drives a WeaveSim and never imports highway-env.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ActionType
from highway_env.envs.common.observation import ObservationType

from hgd.errors import ConfigError
from hgd.world.config import WorldConfig
from hgd.world.geometry import OBS_DIM
from hgd.world.layout import Layout
from hgd.world.sim import EgoState, WeaveSim, checked_seed


class WeaveObservation(ObservationType):
    """The paper's seven features (see hgd.world.observation.observe)."""

    def space(self) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)

    def observe(self) -> np.ndarray:
        return self.env.sim.observe()


class WeaveAction(ActionType):
    """(steering angle in rad, speed command in m/s), clipped to the world's bounds.

    Out-of-range values are clipped to [-max_steering, max_steering] x [0, max_speed];
    a NaN or infinite action is a bug upstream and raises ValueError (WeaveSim.clip).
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
        return self.env.sim.clip(action)

    def act(self, action: Any) -> None:  # highway-env hook; the sim integrates the physics itself
        self.env.sim.last_action = self.clip(action)


class WeaveEnv(AbstractEnv):
    """Weave between stationary cars without leaving the road.

    Construct with `world=WorldConfig(...)` (or a mapping of its fields); highway-env's
    own rendering settings go in `config`.

    reset(seed=s) draws a reproducible random layout; reset(options=...) accepts
      "ego": (x, y, theta, speed) or a mapping with those keys   -- an explicit start state
      "obstacles": [(x, lane), ...] or a Layout                  -- an explicit layout
      "lane": 0 | 1                                              -- start lane (else random; not with ego)
      "allow_off_road": True                                     -- let ego start beyond a road edge
    (every entry checked as hgd.world.sim.WeaveSim.reset says: ConfigError names a bad one)

    info holds this step's events, as hgd.world.sim.WeaveSim defines them: collision,
    collision_start, off_road, departure_start, the running counts collisions and departures,
    departure_time, distance (this step) and travelled; collisions and departures end the
    episode only if the world says so (terminate_on_collision / terminate_on_departure).

    state, layout and last_action are the sim's (`self.sim`, a WeaveSim; its counters too).
    The sim's refusals hold here too: a reset seed that is not a non-negative integer
    (ConfigError), an action that is not two finite numbers (ActionError), a step before the
    first reset or after the episode ended (EpisodeError); render_mode must be None, "human"
    or "rgb_array" (ConfigError).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: dict | None = None,
        render_mode: str | None = None,
        world: WorldConfig | Mapping[str, Any] | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or one of {', '.join(self.metadata['render_modes'])}, "
                              f"got {render_mode!r}")
        config = dict(config or {})
        self.sim = WeaveSim(world if world is not None else config.pop("world", None))
        self.world: WorldConfig = self.sim.world
        self._scene_ready = False
        self._constructing = True
        super().__init__(config, render_mode)
        self._constructing = False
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

    # -- the sim's state --------------------------------------------------------------
    @property
    def state(self) -> EgoState:
        return self.sim.state

    @property
    def layout(self) -> Layout:
        return self.sim.layout

    @property
    def last_action(self) -> tuple[float, float]:
        return self.sim.last_action

    # -- episode --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        if self._constructing:  # AbstractEnv.__init__ resets once: the first episode is the caller's
            return np.zeros(OBS_DIM, dtype=np.float32), {}
        # gymnasium.Env.reset seeds self.np_random (AbstractEnv.reset would rebuild spaces twice);
        # the sim draws from that generator, so gymnasium's seeding is the one in use
        super(AbstractEnv, self).reset(seed=checked_seed(seed))  # gymnasium takes seed=True for 1
        self.sim.np_random = self.np_random
        obs, info = self.sim.reset(options=options)
        self.time, self.steps, self.done = self.sim.time, self.sim.steps, False
        self._scene_ready = False
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.sim.step(action)
        self.time, self.steps = self.sim.time, self.sim.steps
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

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

        w, state = self.world, self.sim.state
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
            ego = Vehicle(road, [state.x, -state.y], -state.theta, state.speed)
            ego.LENGTH, ego.WIDTH = w.ego_length, w.ego_width
            road.vehicles.append(ego)
            self.road = road
            self.controlled_vehicles = [ego]
            self._scene_ready = True
        ego = self.controlled_vehicles[0]
        ego.position = np.array([state.x, -state.y])
        ego.heading = -state.theta
        ego.speed = state.speed
        ego.action = {"steering": -self.last_action[0], "acceleration": 0.0}
        ego.crashed = self.sim.in_collision
