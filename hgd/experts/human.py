"""A simulated human driver: pi_H seen through a person's reaction, hands and temper.

Assumptions (each a parameter; HumanConfig's defaults are the paper-faithful person, and with
all but authority_window at 0 the person labels exactly as pi_H does):
- reaction delay: the person acts on what pi_H would have done `reaction_delay` s ago;
- steering noise: Gaussian noise (std `steering_noise` rad) on the intended angle;
- a steering wheel that moves toward the intended angle with a first-order response
  (time constant `wheel_time_constant` s), not instantly;
- inconsistency: a person does not start every lane change at the same distance; for
  each obstacle the plan distance is drawn uniformly from
  [plan_distance - lane_change_spread, plan_distance] of pi_H's config;
- the authority effect: a person who sees only part of their commands executed
  (shared control, as under DAgger's coin flips) over-corrects. Authority a is an
  exponential moving average (time constant `authority_window` s) of "my last command
  was executed"; the intended correction is scaled by 1 + overcorrection * (1 - a).
  Under continuous control a = 1 and there is no extra gain; under 50/50 switching
  a ~ 0.5 and corrections grow by half the overcorrection (the paper's argument from
  pilot-induced oscillation).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hgd.experts.scripted import ScriptedExpert
from hgd.validate import check_ranges, number
from hgd.world.layout import Layout


@dataclass(frozen=True)
class HumanConfig:
    # Every number has a range (hgd.validate)
    # s, [0, 60]: the person remembers reaction_delay / env.dt intents (at most 60,000 at env.policy_frequency's 1 kHz bound)
    reaction_delay: float = number(0.2, 0, 60)
    steering_noise: float = number(0.01, 0, math.pi)  # rad, std, [0, pi]
    wheel_time_constant: float = number(0.15, 0, 3600)  # s, [0, 3600]
    overcorrection: float = number(1.0, 0, 1000)  # [0, 1000]: extra gain at zero authority
    authority_window: float = number(1.0, 0, 86_400, low_open=True)  # s, (0, one day]
    lane_change_spread: float = number(20.0, 0, 100_000)  # m, [0, 100 km]: env.road_length's bound

    def __post_init__(self) -> None:
        check_ranges(self, "expert.human")


class SimulatedHuman:
    """Stateful: call reset() per rollout, act() every step, feedback() when the person is labelling.

    act() may be called whether or not the person is in control: the person watches
    and forms an intent continuously; the gate decides whether it is executed. After each act(),
    ideal_action is the ideal expert's command at the same state (pi_H with its own plan distance,
    none of the person's delay, noise, wheel lag or over-correction): the reference a label's error
    is measured against.
    """

    def __init__(self, expert: ScriptedExpert, config: HumanConfig, dt: float) -> None:
        self.expert = expert
        self.config = config
        self.dt = dt
        self.delay_steps = round(config.reaction_delay / dt)
        self._wheel_gain = 1.0 if config.wheel_time_constant == 0 else 1.0 - math.exp(-dt / config.wheel_time_constant)
        self._authority_gain = 1.0 - math.exp(-dt / config.authority_window)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start a rollout: clear the person's memory and seed their randomness.

        seed=None means seed 0 (not fresh OS entropy), so a rollout without a seed is
        still reproducible; pass distinct seeds for independent rollouts.
        """
        self.rng = np.random.default_rng(0 if seed is None else seed)
        self._intents: deque[tuple[float, float]] = deque(maxlen=self.delay_steps + 1)
        self._wheel: float | None = None
        self.authority = 1.0
        self._plan_for: int | None = None  # the obstacle the current plan distance was drawn for
        self._plan = self.expert.config.plan_distance
        self.ideal_action = (math.nan, math.nan)

    def act(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[float, float]:
        c = self.config
        if c.lane_change_spread > 0:
            i = self.expert.reference_obstacle(state[0], layout)
            if i != self._plan_for:
                self._plan_for = i
                self._plan = self.expert.config.plan_distance - c.lane_change_spread * float(self.rng.random())
        self._intents.append(self.expert.act(state, layout, self._plan))
        steering, speed = self._intents[0]  # the oldest intent: reaction_delay seconds ago
        steering *= 1.0 + c.overcorrection * (1.0 - self.authority)
        if c.steering_noise > 0:
            steering += c.steering_noise * float(self.rng.standard_normal())
        if self._wheel is None or self._wheel_gain == 1.0:
            self._wheel = steering  # an instant wheel is exact (w + 1.0 * (s - w) can be off by an ulp)
        else:
            self._wheel += self._wheel_gain * (steering - self._wheel)
        limit = self.expert.world.max_steering
        ideal_steering, ideal_speed = self.expert.act(state, layout)
        self.ideal_action = (min(max(ideal_steering, -limit), limit), ideal_speed)
        return min(max(self._wheel, -limit), limit), speed

    def feedback(self, executed: bool) -> None:
        """Tell the person whether their last command was the one executed."""
        self.authority += self._authority_gain * (float(executed) - self.authority)
