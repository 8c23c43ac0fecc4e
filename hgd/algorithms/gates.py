"""A method is a gate: who is in control at each step, and which steps are labelled.

- bc:       the expert is always in control; every step is labelled.
- dagger:   a coin with P(expert) = beta_i picks the executed action each step; every
            visited state gets the expert's label.
- hgdagger: the novice drives until the human gate fires (the state leaves the expert's
            permitted set); the expert keeps control until it hands back; only steps under
            expert control are labelled; each takeover moment is flagged so the novice's
            doubt there goes to the intervention log I.

Beyond the paper, two robot-gated methods (the novice itself asks for help; see each class):
- ensembledagger: EnsembleDAggerGate, the expert acts while the novice's doubt or its
            disagreement with the expert is too large (Menda et al. 2019);
- thriftydagger: ThriftyDAggerGate, the novice asks for help on novelty or risk and the expert
            hands back on agreement and low risk (after Hoque et al. 2021).
A gate that reads the step's observation, doubt and actions defines observe(obs, novice_action,
doubt, expert_action); collect calls it before decide. Gates without it never see them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from hgd.algorithms.records import Records
from hgd.algorithms.risk import RiskModel, failure_labels
from hgd.errors import ConfigError
from hgd.experts.gate import GateConfig, HumanGate
from hgd.validate import check_ranges, number
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

if TYPE_CHECKING:
    from hgd.algorithms.rollout import Novice



class Decision(NamedTuple):
    expert_in_control: bool  # execute the expert's action
    labelled: bool  # keep (observation, expert label) in D_i
    takeover: bool  # the expert is taking control at this step (HG-DAgger)
    attending: bool  # the expert is producing commands (it learns whether they were executed)


# the two decisions most gates make: the expert drives and is labelled; the novice drives alone
EXPERT_DRIVES = Decision(expert_in_control=True, labelled=True, takeover=False, attending=True)
NOVICE_DRIVES = Decision(expert_in_control=False, labelled=False, takeover=False, attending=False)


class Gate(Protocol):
    """Who is in control at each step. Optional: needs_expert (False: collect may run without an
    expert) and observe(obs, novice_action, doubt, expert_action), which collect calls before
    decide for a gate that reads them (the robot-gated gates, the test-time fallback)."""

    needs_novice: bool

    def reset(self, seed: int) -> None: ...

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision: ...


class ExpertOnlyGate:
    """Behavioural cloning: the expert drives, every step is a label."""

    needs_novice = False

    def reset(self, seed: int) -> None:
        pass

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return EXPERT_DRIVES


class NoviceOnlyGate:
    """Evaluation: the novice drives alone; nothing is labelled, the expert never takes over
    and is not attending (collect may then run without an expert)."""

    needs_novice = True
    needs_expert = False

    def reset(self, seed: int) -> None:
        pass

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        return NOVICE_DRIVES


class CoinFlipGate:
    """DAgger with mixing probability beta (for one epoch)."""

    needs_novice = True

    def __init__(self, beta: float) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ConfigError(f"beta must lie in [0, 1], got {beta}")
        self.beta = beta
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        expert = bool(self.rng.random() < self.beta)
        return Decision(expert_in_control=expert, labelled=True, takeover=False, attending=True)


class HumanGatedGate:
    """HG-DAgger: the expert's own judgement of safety gates control (see hgd.experts.gate)."""

    needs_novice = True

    def __init__(self, world: WorldConfig, config: GateConfig | None = None) -> None:
        self.human_gate = HumanGate(world, config)

    def reset(self, seed: int) -> None:
        self.human_gate.reset()

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        in_control, taking_over = self.human_gate.update(state, layout)
        return Decision(expert_in_control=in_control, labelled=in_control, takeover=taking_over, attending=in_control)


class PersonIntent(Protocol):
    takeover: bool  # the person means to take control (wheel past its dead band, the takeover key)
    handback: bool  # the hand-back key/button was pressed since the last read


class Attending(Protocol):
    """What PersonGate reads of the expert: its latest command (hgd.person.expert.PersonExpert)."""

    @property
    def command(self) -> PersonIntent: ...


class PersonGate:
    """HG-DAgger with a real person (hgd.person): the novice drives until the person's takeover
    intent begins (wheel out of its dead band, or the takeover key/button); the person then
    drives, every step labelled, until they press hand back. A takeover needs the intent to
    begin anew: handing back with the wheel still turned does not retake control at once.

    Reads the command PersonExpert.act read this step (collect calls act before decide).
    """

    needs_novice = True

    def __init__(self, expert: Attending) -> None:
        self.expert = expert
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._intent = False

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        command = self.expert.command
        takeover = not self.in_control and command.takeover and not self._intent
        self._intent = command.takeover
        if takeover:
            self.in_control = True
        elif self.in_control and command.handback:
            self.in_control = False
        return Decision(expert_in_control=self.in_control, labelled=self.in_control, takeover=takeover,
                        attending=self.in_control)


# --------------------------------------------------------------------------------------------
# Robot-gated methods (beyond the paper): the novice decides when it needs the expert.
# --------------------------------------------------------------------------------------------


def _positive(key: str, value: object) -> float:
    """`value` as a positive finite float, else a ConfigError naming `key`."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{key} must be a positive finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RobotGateConfig:
    """Settings of the robot-gated methods (config keys robot.<name>). How the defaults were chosen
    (the pilot numbers: N_1 of the paper config, training seed 1, its epoch-1 rollouts):

    tau_doubt        EnsembleDAgger's doubt threshold tau_d. HG-DAgger's learned tau is the natural
                     value but exists only after HG-DAgger's run; the rule is a fixed number, the
                     mean learned tau of the committed five-seed paper run rounded to one significant
                     digit, so ensembledagger does not wait on hgdagger: 0.01 (the run after the
                     novice stopped reading features constant in D: mean 0.0147, 0.0008 .. 0.024 over
                     seeds; before it, with the envelope-respecting permitted set, mean 0.021 gave
                     0.02; with max_heading 0.35, 0.79e-3 gave 1e-3). Pass a seed's own tau to tie the two.
    tau_discrepancy  EnsembleDAgger's tau_c on ||pi_N(o) - pi_H(o)||_2 (rad and m/s; the speed
                     commands agree to < 1e-5 m/s on D_BC, so it is the steering's): the steering
                     disagreement that, held for 1 s at the expert's 4.5 m/s with the 2.65 m wheelbase,
                     moves the car sideways by the human gate's lateral_margin 0.2 m,
                     2 * 2.65 * 0.2 / 4.5**2 = 0.052, rounded to 0.05 (N_1 against its own labels on
                     D_BC: median 0.005, p99 0.07; at HG-DAgger's takeovers: median 0.24).
    alpha            ThriftyDAgger's target intervention rate: 0.01, Hoque et al.'s own default. Its
                     novelty threshold is a quantile of doubts on D, where N_i is surer than on its
                     own states: in the pilot the expert drove 7.4 % of epoch 1 (alpha 0.05: 8.7 %;
                     HG-DAgger 3.7 %, and 4.5 % over the committed five seeds).
    risk_horizon_s   the risk classifier's horizon: a collision or departure within this many
                     seconds; 2.5 s, the human gate's own look-ahead (gate.ttc) for unsafe states.
    agreement_tolerance  ThriftyDAgger hands back when ||pi_N - pi_H||_2 <= this. None (default):
                     Hoque et al.'s rule refit each epoch, the mean ||pi_N(o) - label|| of N_i over
                     D (0.0074 for the pilot's N_1).
    """

    # Ranges (hgd.validate): the thresholds are positive, (0, 1e6], far above any doubt or action
    # gap (doubts of N_1 ~1e-3, actions within rad and m/s of each other); the horizon is at most an hour
    tau_doubt: float = number(0.01, 0, 1_000_000, low_open=True)  # (0, 1e6]
    tau_discrepancy: float = number(0.05, 0, 1_000_000, low_open=True)  # (0, 1e6]
    alpha: float = number(0.01, 0, 1, low_open=True, high_open=True)  # (0, 1)
    risk_horizon_s: float = number(2.5, 0, 3600, low_open=True)  # s, (0, 3600]
    agreement_tolerance: float | None = number(None, 0, 1_000_000, low_open=True)  # (0, 1e6] or None

    def __post_init__(self) -> None:
        check_ranges(self, "robot")


def discrepancy(novice_action: Sequence[float], expert_action: Sequence[float]) -> float:
    """||pi_N(o) - pi_H(o)||_2 of one step's (steering, speed) commands (NaN if either is NaN)."""
    return math.hypot(float(novice_action[0]) - float(expert_action[0]),
                      float(novice_action[1]) - float(expert_action[1]))


class EnsembleDAggerGate:
    """EnsembleDAgger (Menda, Driggs-Campbell, Kochenderfer 2019): the novice acts while its doubt
    <= tau_doubt and ||pi_N(o) - pi_H(o)|| <= tau_discrepancy; otherwise the expert acts and the step
    is labelled. The decision is remade every step (no hysteresis); a takeover is a step where the
    expert gets control it did not have at the step before. A NaN doubt or action counts as unsafe.

    Differences from the original: only expert-driven steps are labelled (as HG-DAgger, so the
    label budgets compare), and the discrepancy test needs pi_H(o) at every step, so the simulated
    person is attending throughout (told whether each command was executed: shared control).
    """

    needs_novice = True

    def __init__(self, tau_doubt: float, tau_discrepancy: float) -> None:
        self.tau_doubt = _positive("robot.tau_doubt", tau_doubt)
        self.tau_discrepancy = _positive("robot.tau_discrepancy", tau_discrepancy)
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._novice_ok: bool | None = None

    def observe(self, obs: object, novice_action: Sequence[float], doubt: float,
                expert_action: Sequence[float]) -> None:
        self._novice_ok = doubt <= self.tau_doubt and discrepancy(novice_action, expert_action) <= self.tau_discrepancy

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        if self._novice_ok is None:
            raise RuntimeError("EnsembleDAggerGate.decide needs observe(...) first at every step")
        expert = not self._novice_ok
        self._novice_ok = None
        takeover = expert and not self.in_control
        self.in_control = expert
        return Decision(expert_in_control=expert, labelled=expert, takeover=takeover, attending=True)


def novelty_threshold(doubts: np.ndarray, alpha: float) -> float:
    """The (1 - alpha) quantile of `doubts` (numpy's linear interpolation): about a share alpha lie above."""
    values = np.asarray(doubts, dtype=np.float64).reshape(-1)
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise ConfigError("novelty threshold: no finite doubt to take a quantile of")
    return float(np.quantile(values, 1.0 - alpha))


class ThriftyDAggerGate:
    """After ThriftyDAgger (Hoque et al. 2021). The novice drives until it asks for help, on
    novelty (doubt > novelty_threshold) or on risk (risk(o) > risk_takeover); the expert then drives,
    every step labelled, until it hands back: its action and the novice's agree
    (||pi_N - pi_H|| <= agreement_tolerance), the risk is low (<= risk_handback) and the state is
    not novel. `from_data` sets the thresholds for an epoch.

    What differs from the original, and why:
    - risk is not 1 - Q from a safety critic learned by RL: it is a logistic-regression estimate
      of P(collision or departure within risk_horizon_s | o) (hgd.algorithms.risk.RiskModel) fit on
      this method's earlier rollouts' own outcomes, which the protocol already records; it is an
      estimate under the earlier epochs' gated policy, not the novice's own value, and in epoch 1
      (no rollouts yet) there is none: risk 0, novelty only.
    - thresholds are refit once per epoch, not after every episode: novelty from N_i's doubts on
      its training data D (the original's first estimate, on held-out demonstrations), risk from
      the classifier's estimates on the novice-driven rows it was fit on ((1 - alpha) quantile to
      take over, the median to hand back, as in the original's code).
    - hand-back also requires doubt <= novelty_threshold, so a hand-back is not undone at the next
      step by the novelty test (one switch, not two).
    """

    needs_novice = True

    def __init__(self, novelty_threshold: float, agreement_tolerance: float, risk: RiskModel | None = None,
                 risk_takeover: float = math.inf, risk_handback: float = math.inf) -> None:
        self.novelty_threshold = _positive("novelty threshold", novelty_threshold)
        self.agreement_tolerance = _positive("robot.agreement_tolerance", agreement_tolerance)
        self.risk, self.risk_takeover, self.risk_handback = risk, float(risk_takeover), float(risk_handback)
        self.reset(0)

    @classmethod
    def from_data(cls, novice: Novice, dataset: Records, history: Sequence[Records], config: RobotGateConfig,
                  dt: float) -> ThriftyDAggerGate:
        """The epoch's gate: N_i (`novice`), D (`dataset`, what N_i was trained on) and this method's
        earlier rollouts (`history`, epochs 1 .. i-1; empty in epoch 1: no risk model)."""
        obs, labels = dataset.training_arrays()
        actions, doubts = novice.act_and_doubt(obs)
        tolerance = config.agreement_tolerance
        if tolerance is None:
            tolerance = float(np.mean(np.linalg.norm(np.asarray(actions, np.float64) - labels, axis=1)))
        past = Records.concatenate([r for r in history if len(r)])
        if len(past) == 0:
            return cls(novelty_threshold(doubts, config.alpha), tolerance)
        horizon = max(1, round(config.risk_horizon_s / dt))
        risk = RiskModel.fit(past.obs, failure_labels(past, horizon))
        own = past.obs[~past.expert_in_control] if (~past.expert_in_control).any() else past.obs
        estimates = risk.predict(own)
        return cls(novelty_threshold(doubts, config.alpha), tolerance, risk,
                   float(np.quantile(estimates, 1.0 - config.alpha)), float(np.median(estimates)))

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._step: tuple | None = None

    def observe(self, obs: np.ndarray, novice_action: Sequence[float], doubt: float,
                expert_action: Sequence[float]) -> None:
        self._step = (obs, novice_action, doubt, expert_action)

    def risk_of(self, obs: np.ndarray) -> float:
        return 0.0 if self.risk is None else self.risk.predict_one(obs)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        if self._step is None:
            raise RuntimeError("ThriftyDAggerGate.decide needs observe(...) first at every step")
        obs, novice_action, doubt, expert_action = self._step
        self._step = None
        familiar = doubt <= self.novelty_threshold  # False for a NaN doubt
        if not self.in_control:
            if familiar and not self.risk_of(obs) > self.risk_takeover:
                return NOVICE_DRIVES
            self.in_control = True
            return Decision(expert_in_control=True, labelled=True, takeover=True, attending=True)
        if (familiar and discrepancy(novice_action, expert_action) <= self.agreement_tolerance
                and self.risk_of(obs) <= self.risk_handback):
            self.in_control = False
            return NOVICE_DRIVES
        return EXPERT_DRIVES
