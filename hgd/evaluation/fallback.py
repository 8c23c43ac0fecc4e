"""The paper's future work at test time: a doubt-gated hierarchical controller.

The novice drives; whenever its doubt exceeds multiple x tau (tau: HG-DAgger's learned risk
threshold) a fallback controller takes over, until the doubt falls below tau again (hysteresis;
for multiple < 1 the hand-back level is multiple x tau as well, so a lower take-over level is not
undercut). The novice keeps reading the road and reporting its doubt while the fallback drives.
Fallbacks:
  brake   pure pursuit of the nearest lane's centre line with speed command 0 (a minimal-risk
          stop: trades collisions for stalls);
  expert  the scripted pi_H (hgd.experts.scripted, through the `ideal` simulated person: no delay,
          noise or over-correction) as an idealised safety driver.

Every drive runs through the one rollout loop, hgd.algorithms.rollout.collect, on given episodes,
with FallbackGate over the novice and the fallback in the expert's seat: in the records
expert_in_control marks the fallback driving, takeover its engagements, nothing is labelled.
A summary is hgd.evaluation.driving.summarise plus the fallback's share of time and
engagements (hgd.algorithms.burden).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

from hgd.algorithms.burden import burden
from hgd.algorithms.gates import Decision
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Episode, Expert, Novice, collect
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import summarise
from hgd.experts.human import SimulatedHuman, human_preset
from hgd.experts.scripted import ExpertConfig, ScriptedExpert
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout
from hgd.world.sim import WeaveSim

FALLBACKS = ("brake", "expert")
MULTIPLES = (0.33, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0)  # fallback_curve's default tau multiples


def _level(key: str, value: object, *, infinite: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value) or value <= 0 \
            or (math.isinf(value) and not infinite):
        kind = "number" if infinite else "finite number"
        raise ConfigError(f"fallback: {key} must be a positive {kind}, got {value!r}")
    return float(value)


class FallbackGate:
    """The fallback engages at a step whose doubt > engage and keeps control until a step whose
    doubt < release (release <= engage); a NaN doubt engages and never releases."""

    needs_novice = True

    def __init__(self, engage: float, release: float) -> None:
        self.engage, self.release = float(engage), float(release)
        if not self.release <= self.engage:
            raise ConfigError(f"fallback: the release level {release!r} must not exceed the engage level {engage!r}")
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._doubt = math.nan

    def observe(self, obs: object, novice_action: object, doubt: float, expert_action: object) -> None:
        self._doubt = doubt

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        doubt = self._doubt
        takeover = not self.in_control and not doubt <= self.engage
        if takeover:
            self.in_control = True
        elif self.in_control and doubt < self.release:
            self.in_control = False
        return Decision(self.in_control, False, takeover, self.in_control)


class BrakeController:
    """Fallback "brake": steer by pure pursuit to the centre of the lane the car is over (the
    nearest lane off the road), speed command 0. Has the Expert interface collect drives."""

    def __init__(self, world: WorldConfig, config: ExpertConfig | None = None) -> None:
        self.world, self.config = world, config or ExpertConfig()

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, state: tuple[float, float, float, float], layout: Layout) -> tuple[float, float]:
        w, c = self.world, self.config
        _, y, theta, speed = state
        lookahead = max(c.lookahead_min, c.lookahead_time * speed)
        alpha = math.atan2(w.lane_center(0 if y >= 0.0 else 1) - y, lookahead) - theta
        steering = math.atan(2.0 * w.wheelbase * math.sin(alpha) / lookahead)
        return min(max(steering, -c.max_steering), c.max_steering), 0.0

    def feedback(self, executed: bool) -> None:
        pass


class FallbackPolicy:
    """`novice` with a doubt-gated `fallback` ("brake" or "expert"): engages above multiple x tau,
    hands back below min(1, multiple) x tau. multiple may be math.inf (the novice alone)."""

    def __init__(self, novice: Novice, fallback: str, tau: float, multiple: float, *,
                 driver: ExpertConfig | None = None) -> None:
        if fallback not in FALLBACKS:
            raise ConfigError(f"fallback: unknown fallback {fallback!r} (known: {', '.join(FALLBACKS)})")
        if not callable(getattr(novice, "act_and_doubt", None)):
            raise ConfigError(f"fallback: the novice {type(novice).__name__} has no act_and_doubt(obs)")
        self.novice, self.fallback, self.driver = novice, fallback, driver or ExpertConfig()
        self.tau = _level("tau", tau)
        self.multiple = _level("multiple", multiple, infinite=True)

    @property
    def engage(self) -> float:
        return self.multiple * self.tau

    @property
    def release(self) -> float:
        return min(1.0, self.multiple) * self.tau

    def gate(self) -> FallbackGate:
        return FallbackGate(self.engage, self.release)

    def controller(self, world: WorldConfig) -> Expert:
        if self.fallback == "brake":
            return BrakeController(world, self.driver)
        return SimulatedHuman(ScriptedExpert(world, self.driver), human_preset("ideal"), world.dt)

    def drive(self, world: WorldConfig, episodes: Sequence[Episode],
              progress: Callable[[int], None] | None = None) -> Records:
        """Every step of the drives of `episodes` (rollout j drove episodes[j]); progress(k) after drive k."""
        if not episodes:
            raise DataError("episodes: need at least one episode to drive")
        drives = itertools.count(1)
        ended = None if progress is None else (lambda _: progress(next(drives)))
        return collect(WeaveSim(world=world), self.controller(world), self.gate(), self.novice, seed=0, epoch=0,
                       episodes=episodes, on_rollout_end=ended)


def fallback_summary(records: Records, world: WorldConfig, cfg: EvalConfig, episodes: Sequence[Episode]
                     ) -> dict[str, Any]:
    """summarise's keys plus fallback_share (of the steps driven), fallback_time_s, engagements,
    mean_fallback_s (per engagement) and switches_per_km (hgd.algorithms.burden)."""
    b = burden(records, world.dt)
    return {**summarise(records, world, cfg, episodes), "fallback_share": b["expert_share"],
            "fallback_time_s": b["expert_time_s"], "engagements": b["interventions"],
            "mean_fallback_s": b["mean_intervention_s"], "switches_per_km": b["context_switches_per_km"]}


def fallback_curve(novice: Novice, world: WorldConfig, episodes: Sequence[Episode], cfg: EvalConfig, tau: float,
                   multiples: Sequence[float] = MULTIPLES, fallback: str = "brake", *,
                   driver: ExpertConfig | None = None, progress: Callable[[int], None] | None = None
                   ) -> list[dict[str, Any]]:
    """One fallback_summary per tau multiple (in the order given), each with multiple, engage
    (= multiple x tau), release and fallback; progress(k) after the k-th multiple."""
    if len(multiples) == 0:
        raise ConfigError("fallback: multiples must list at least one tau multiple")
    out = []
    for k, multiple in enumerate(multiples, start=1):
        policy = FallbackPolicy(novice, fallback, tau, multiple, driver=driver)
        records = policy.drive(world, episodes)
        out.append({"multiple": float(multiple), "engage": policy.engage, "release": policy.release,
                    "fallback": fallback, **fallback_summary(records, world, cfg, episodes)})
        if progress is not None:
            progress(k)
    return out

