"""The paper's future work at test time: a doubt-gated hierarchical controller.

The novice drives; whenever its doubt exceeds multiple x tau (tau: HG-DAgger's learned risk
threshold) a fallback controller takes over, until the doubt falls below tau again (hysteresis;
for multiple < 1 the hand-back level is multiple x tau as well, so a lower take-over level is not
undercut) and the fallback has driven at least hold_s seconds (a minimum hold, as the human gate's
min_hold: without it a level that the doubt hovers around hands control back and forth every
step). The novice keeps reading the road and reporting its doubt while the fallback drives.
Fallbacks:
  brake   pure pursuit of the nearest lane's centre line with speed command 0 (a minimal-risk
          stop: trades collisions for stalls);
  expert  the scripted pi_H (hgd.experts.scripted) through the simulated person `person` (a
          HumanConfig, given: an idealised safety driver has no delay, noise or over-correction).

Every drive is one of the rollout loop's (hgd.algorithms.rollout.collect) on given episodes, stepped
together with the others (hgd.algorithms.together, the same Records byte for byte), with
FallbackGate over the novice and the fallback in the expert's seat: in the records
expert_in_control marks the fallback driving, takeover its engagements, nothing is labelled.
A summary is hgd.evaluation.driving.summarise plus the fallback's share of time and
engagements (hgd.algorithms.burden).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from hgd.algorithms.burden import burden
from hgd.algorithms.gates import Decision
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Episode, Expert, Novice
from hgd.algorithms.together import Seat, drive_groups, drive_together
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import summarise
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ExpertConfig, ScriptedExpert
from hgd.validate import Range, check_number
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

FALLBACKS = ("brake", "expert")


def _level(key: str, value: object, *, infinite: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value) or value <= 0 \
            or (math.isinf(value) and not infinite):
        kind = "number" if infinite else "finite number"
        raise ConfigError(f"fallback: {key} must be a positive {kind}, got {value!r}")
    return float(value)


class FallbackGate:
    """The fallback engages at a step whose doubt > engage and keeps control until a step whose
    doubt < release (release <= engage) at least `hold` steps after it engaged (hold 0 or 1: the
    next step may release); a NaN doubt engages and never releases."""

    needs_novice = True

    def __init__(self, engage: float, release: float, hold: int = 0) -> None:
        self.engage, self.release = float(engage), float(release)
        if not self.release <= self.engage:
            raise ConfigError(f"fallback: the release level {release!r} must not exceed the engage level {engage!r}")
        if isinstance(hold, bool) or not isinstance(hold, int) or hold < 0:
            raise ConfigError(f"fallback: the hold must be a whole number of steps >= 0, got {hold!r}")
        self.hold = hold
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._doubt = math.nan
        self._held = 0

    def observe(self, obs: object, novice_action: object, doubt: float, expert_action: object) -> None:
        self._doubt = doubt

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        doubt = self._doubt
        takeover = not self.in_control and not doubt <= self.engage
        if takeover:
            self.in_control, self._held = True, 0
        elif self.in_control:
            self._held += 1
            if self._held >= self.hold and doubt < self.release:
                self.in_control = False
        return Decision(expert_in_control=self.in_control, labelled=False, takeover=takeover,
                        attending=self.in_control)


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
    hands back below min(1, multiple) x tau once it has driven hold_s seconds. multiple may be
    math.inf (the novice alone)."""

    def __init__(self, novice: Novice, fallback: str, tau: float, multiple: float, *,
                 driver: ExpertConfig | None = None, person: HumanConfig | None = None, hold_s: float = 0.0) -> None:
        if fallback not in FALLBACKS:
            raise ConfigError(f"fallback: unknown fallback {fallback!r} (known: {', '.join(FALLBACKS)})")
        if fallback == "expert" and not isinstance(person, HumanConfig):
            raise ConfigError(f"fallback: the expert fallback needs person, the HumanConfig of the simulated person "
                              f"around pi_H, got {type(person).__name__}")
        if not callable(getattr(novice, "act_and_doubt", None)):
            raise ConfigError(f"fallback: the novice {type(novice).__name__} has no act_and_doubt(obs)")
        self.novice, self.fallback, self.driver, self.person = novice, fallback, driver or ExpertConfig(), person
        self.tau = _level("tau", tau)
        self.multiple = _level("multiple", multiple, infinite=True)
        check_number("fallback: hold_s (seconds)", hold_s, Range(0, math.inf, high_open=True))
        self.hold_s = float(hold_s)

    @property
    def engage(self) -> float:
        return self.multiple * self.tau

    @property
    def release(self) -> float:
        return min(1.0, self.multiple) * self.tau

    def gate(self, dt: float = math.inf) -> FallbackGate:
        """The gate for steps of dt seconds (the hold in whole steps, rounded up)."""
        return FallbackGate(self.engage, self.release, math.ceil(self.hold_s / dt - 1e-9) if self.hold_s else 0)

    def controller(self, world: WorldConfig) -> Expert:
        if self.fallback == "brake":
            return BrakeController(world, self.driver)
        return SimulatedHuman(ScriptedExpert(world, self.driver), self.person, world.dt)

    def seat(self, world: WorldConfig) -> Seat:
        """A fresh gate and fallback controller for one drive."""
        return Seat(self.gate(world.dt), self.controller(world))

    def drive(self, world: WorldConfig, episodes: Sequence[Episode],
              progress: Callable[[int], None] | None = None) -> Records:
        """Every step of the drives of `episodes` (rollout j drove episodes[j]), stepped together: the
        Records of collect(WeaveSim, controller, gate, novice, seed=0, epoch=0, episodes=episodes)
        (hgd.algorithms.together); progress(k) after drive k."""
        if not episodes:
            raise DataError("episodes: need at least one episode to drive")
        return drive_together(self.novice, world, episodes, progress, seats=[self.seat(world) for _ in episodes])


def fallback_summary(records: Records, world: WorldConfig, cfg: EvalConfig, episodes: Sequence[Episode]
                     ) -> dict[str, Any]:
    """summarise's keys plus fallback_share (of the steps driven), fallback_time_s, engagements,
    mean_fallback_s (per engagement) and switches_per_km (hgd.algorithms.burden)."""
    b = burden(records, world.dt)
    return {**summarise(records, world, cfg, episodes), "fallback_share": b["expert_share"],
            "fallback_time_s": b["expert_time_s"], "engagements": b["interventions"],
            "mean_fallback_s": b["mean_intervention_s"], "switches_per_km": b["context_switches_per_km"]}


def fallback_curves(novice: Novice, world: WorldConfig, episodes: Sequence[Episode], cfg: EvalConfig, tau: float,
                    multiples: Sequence[float] | None = None, fallbacks: Sequence[str] = ("brake",), *,
                    driver: ExpertConfig | None = None, person: HumanConfig | None = None, hold_s: float | None = None,
                    progress: Callable[[int], None] | None = None) -> dict[str, list[dict[str, Any]]]:
    """{fallback: one fallback_summary per tau multiple (in the order given; default
    cfg.fallback.multiples)}, each with multiple, engage (= multiple x tau), release, hold_s (default
    cfg.fallback.hold_s) and fallback. Every policy's drives of `episodes` are stepped together
    (hgd.algorithms.together.drive_groups: each policy's Records as its own collect would give them);
    progress(k) after the k-th drive to end."""
    multiples = cfg.fallback.multiples if multiples is None else multiples
    hold_s = cfg.fallback.hold_s if hold_s is None else hold_s
    if len(multiples) == 0:
        raise ConfigError("fallback: multiples must list at least one tau multiple")
    if not episodes:
        raise DataError("episodes: need at least one episode to drive")
    policies = [FallbackPolicy(novice, fallback, tau, multiple, driver=driver, person=person, hold_s=hold_s)
                for fallback in fallbacks for multiple in multiples]
    drives = drive_groups(novice, world, [(episodes, [p.seat(world) for _ in episodes]) for p in policies], progress)
    out: dict[str, list[dict[str, Any]]] = {f: [] for f in fallbacks}
    for policy, records in zip(policies, drives):
        out[policy.fallback].append({"multiple": float(policy.multiple), "engage": policy.engage,
                                     "release": policy.release, "hold_s": policy.hold_s, "fallback": policy.fallback,
                                     **fallback_summary(records, world, cfg, episodes)})
    return out
