"""The robot-gated methods' settings (RobotGateConfig), their rules on held-out demonstrations, and
EnsembleDAgger's gate (Menda, Driggs-Campbell, Kochenderfer 2019). ThriftyDAgger's gate is
hgd.algorithms.thrifty, its risk critic hgd.algorithms.critic.

Held-out D_BC: the rows of D_BC that N_1's fit held out of its gradient steps (its validation split,
hgd.novice.split.held_out_rows); the rest are N_1's training rows. Both robot-gated methods read
their first thresholds there, as ThriftyDAgger's reference code does with its 10 % of held-out
demonstrations (thrifty/algos/thriftydagger.py: `held_out_data`, `switch2human_thresh`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hgd.algorithms.gates import Decision, cause_bit
from hgd.algorithms.records import Records
from hgd.errors import ConfigError, DataError
from hgd.novice.split import held_out_rows
from hgd.validate import Range, check_number, check_ranges, number
from hgd.world.layout import Layout

if TYPE_CHECKING:
    from hgd.novice.ensemble import Ensemble

MAX_CRITIC_LAYERS = 8
CRITIC_WIDTHS = Range(1, 1024)  # units per hidden layer of each twin critic


@dataclass(frozen=True)
class RobotGateConfig:
    """Settings of the robot-gated methods (config keys methods.<m>.robot.<name>; hgd.algorithms.methods
    lists which each method reads). Each default by a written rule, none from HG-DAgger's results:

    alpha            the share of held-out demonstrations on which the novice would ask for help:
                     0.01, ThriftyDAgger's target intervention rate (the reference's target_rate
                     default), for both methods.
    tau_doubt        EnsembleDAgger's doubt threshold; None: N_1's doubt on held-out D_BC at its
                     (1 - alpha) order statistic with at least tail_rows rows above it (upper_quantile).
    tau_discrepancy  EnsembleDAgger's ||pi_N(o) - pi_H(o)||_2 threshold; None: the same order statistic
                     of N_1's ||pi_N(o) - label|| on held-out D_BC.
    tail_rows        EnsembleDAgger's thresholds leave at least this many of the n held-out rows above
                     them (a tenth of the rows where n < 10 tail_rows): 50, so that the share of held-out
                     states above tau rests on 50 rows (its relative standard error, binomial, at most
                     1/sqrt(50) = 14 %), not on the 9 that alpha = 0.01 leaves of D_BC's 1,000 held-out
                     rows; with the paper's sizes the thresholds are the 51st largest of 1,000 (a rate
                     of 5.1 %). ThriftyDAgger's first threshold keeps the reference's rule (no tail).
    agreement_tolerance  ThriftyDAgger hands back when ||pi_N - pi_H||^2 < this; None: the reference's
                     switch2robot_thresh, the mean ||pi_N(o) - label||^2 of N_1 over D_BC's training rows.
    risk_takeover, risk_handback  ThriftyDAgger's risk thresholds on Q_R before its first refit: 0.48
                     and 0.495, the reference's a priori values (switch2human_thresh2, switch2robot_thresh2).
    refit_after      the thresholds are refit after an episode once more than this many novice-driven
                     steps of the epoch have been seen: 25, the reference's (thriftydagger.py:445).
    gamma            the critic's discount: 0.9999, the reference's.
    success_horizon  the reference's episode length MAX_EP_LEN, 175 steps (run_thriftydagger.py:167): a
                     success is this many steps without a collision or departure (hgd.algorithms.critic);
                     the gate refits its thresholds after every segment of this many steps of a road
                     (hgd.algorithms.thrifty); the novice-only episodes last at most this many steps.
    critic_hidden    each twin critic's hidden widths: (32, 32), the novice's (the reference gives its
                     critics its policy's hidden sizes and activation; tanh here, as the novice).
    critic_learning_rate  Adam's: 1e-3, the reference's pi_lr (which its critics share).
    critic_batch, critic_steps  50 transitions per gradient step, 12,500 steps per epoch: the reference's
                     batch_size // 2 and bc_epochs x grad_steps x 5 (thriftydagger.py:478-481).
    critic_polyak    the target critics move by 1 - polyak toward the critics every second step: 0.995,
                     the reference's (thriftydagger.py:274-278).
    critic_positive_fraction  the share of each batch drawn from the successful transitions: 0.1, the
                     reference's pos_fraction.
    novice_episodes  episodes (each at most success_horizon steps from a road's start) the novice drives
                     alone each epoch to train the critic on: 10, the reference's num_test_episodes.
    """

    # Ranges (hgd.validate): shares in (0, 1) or [0, 1]; thresholds positive, far above any doubt or
    # action gap; the critic's sizes bounded where they drive training time and memory
    alpha: float = number(0.01, 0, 1, low_open=True, high_open=True)  # (0, 1)
    tau_doubt: float | None = number(None, 0, 1_000_000, low_open=True)  # (0, 1e6] or None (the rule)
    tau_discrepancy: float | None = number(None, 0, 1_000_000, low_open=True)  # (0, 1e6] or None (the rule)
    agreement_tolerance: float | None = number(None, 0, 1_000_000, low_open=True)  # (0, 1e6] or None (the rule)
    risk_takeover: float = number(0.48, 0, 1)  # [0, 1], a Q_R value
    risk_handback: float = number(0.495, 0, 1)  # [0, 1], a Q_R value
    refit_after: int = number(25, 0, 10_000_000)  # [0, 10 million] novice-driven steps
    gamma: float = number(0.9999, 0, 1, low_open=True)  # (0, 1]
    success_horizon: int = number(175, 1, 10_000_000)  # [1, 10 million] steps
    critic_hidden: tuple[int, ...] = (32, 32)  # 1 to 8 layers, each of [1, 1024] units
    critic_learning_rate: float = number(1e-3, 0, 1, low_open=True)  # (0, 1]
    critic_batch: int = number(50, 1, 100_000)  # [1, 100,000] transitions per step
    critic_steps: int = number(12_500, 0, 1_000_000)  # [0, 1 million] gradient steps per epoch
    critic_polyak: float = number(0.995, 0, 1, high_open=True)  # [0, 1)
    critic_positive_fraction: float = number(0.1, 0, 1)  # [0, 1]
    novice_episodes: int = number(10, 0, 1_000)  # [0, 1,000] episodes per epoch
    tail_rows: int = number(50, 0, 1_000_000)  # [0, 1 million] held-out rows

    def __post_init__(self) -> None:
        check_ranges(self, "robot")
        hidden = self.critic_hidden
        if isinstance(hidden, (str, bytes)) or not isinstance(hidden, Sequence) or not 1 <= len(hidden) <= MAX_CRITIC_LAYERS:
            raise ConfigError(f"robot.critic_hidden must list 1 to {MAX_CRITIC_LAYERS} layer widths, got {hidden!r}")
        for i, width in enumerate(hidden):
            check_number(f"robot.critic_hidden[{i}]", width, CRITIC_WIDTHS, integer=True)
        object.__setattr__(self, "critic_hidden", tuple(int(w) for w in hidden))


def upper_quantile(values: np.ndarray, alpha: float, tail: int = 0) -> float:
    """The reference's (1 - alpha) order statistic sorted(values)[int((1 - alpha) * n)] over the n finite
    values, lowered where needed to leave at least min(tail, n // 10) values above it."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    v = np.sort(v[np.isfinite(v)])
    if v.size == 0:
        raise DataError("a quantile threshold needs at least one finite value")
    above = min(int(tail), v.size // 10)
    return float(v[min(int((1 - alpha) * v.size), v.size - 1 - above)])


class HeldOut(NamedTuple):
    """N_1 on D_BC: its doubt and ||pi_N - label|| on the held-out rows, and ||pi_N - label||^2 on its training rows."""

    doubts: np.ndarray
    discrepancies: np.ndarray
    train_squared: np.ndarray


def held_out(first_novice: Ensemble, seed_data: Records) -> HeldOut:
    """N_1 (`first_novice`) on D_BC (`seed_data`, the rows it was fit on, in order)."""
    obs, labels = seed_data.training_arrays()
    config = first_novice.config
    rows = np.zeros(len(obs), dtype=bool)
    rows[held_out_rows(len(obs), config.validation_fraction, config.seed)] = True
    actions, doubts = first_novice.act_and_doubt(obs)
    gaps = np.asarray(actions, np.float64) - labels
    squared = np.einsum("ij,ij->i", gaps, gaps)
    return HeldOut(np.asarray(doubts, np.float64)[rows], np.sqrt(squared[rows]), squared[~rows])


def discrepancy(novice_action: Sequence[float], expert_action: Sequence[float]) -> float:
    """||pi_N(o) - pi_H(o)||_2 of one step's (steering, speed) commands (NaN if either is NaN)."""
    return math.hypot(float(novice_action[0]) - float(expert_action[0]),
                      float(novice_action[1]) - float(expert_action[1]))


DOUBT, DISCREPANCY = cause_bit("doubt"), cause_bit("discrepancy")


class EnsembleDAggerGate:
    """EnsembleDAgger (Menda, Driggs-Campbell, Kochenderfer 2019): the novice acts while its doubt
    <= tau_doubt and ||pi_N(o) - pi_H(o)|| <= tau_discrepancy; otherwise the expert acts. As DAgger,
    the expert labels every visited state, whoever acts (the label budget counts them all), and the
    person is told at every step whether their command was executed (Decision.attending): a label
    the novice's action overrode is a label given without control, as under DAgger's coin (the one
    person model of hgd.algorithms.gates). The decision is remade every step (no hysteresis); a
    takeover is a step where the expert gets control it did not have at the step before, its cause
    the test(s) that failed (a NaN doubt or action fails its test). from_data sets both thresholds
    by their rules.

    Differences from the original (tabled in the README): the thresholds are set by a rule on
    held-out demonstrations rather than by hand.
    """

    needs_novice = True

    def __init__(self, tau_doubt: float, tau_discrepancy: float) -> None:
        self.tau_doubt = _positive("robot.tau_doubt", tau_doubt)
        self.tau_discrepancy = _positive("robot.tau_discrepancy", tau_discrepancy)
        self.reset(0)

    @classmethod
    def from_data(cls, first_novice: Ensemble, seed_data: Records, config: RobotGateConfig) -> EnsembleDAggerGate:
        """tau_doubt and tau_discrepancy from the config, or by their rule on held-out D_BC where None."""
        tau_d, tau_c = config.tau_doubt, config.tau_discrepancy
        if tau_d is None or tau_c is None:
            h = held_out(first_novice, seed_data)
            tau_d = upper_quantile(h.doubts, config.alpha, config.tail_rows) if tau_d is None else tau_d
            tau_c = upper_quantile(h.discrepancies, config.alpha, config.tail_rows) if tau_c is None else tau_c
        return cls(tau_d, tau_c)

    def reset(self, seed: int) -> None:
        self.in_control = False
        self._failed: int | None = None

    def observe(self, obs: object, novice_action: Sequence[float], doubt: float,
                expert_action: Sequence[float]) -> None:
        doubtful = not doubt <= self.tau_doubt
        apart = not discrepancy(novice_action, expert_action) <= self.tau_discrepancy
        self._failed = (DOUBT if doubtful else 0) | (DISCREPANCY if apart else 0)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        if self._failed is None:
            raise RuntimeError("EnsembleDAggerGate.decide needs observe(...) first at every step")
        failed, self._failed = self._failed, None
        expert = failed != 0
        takeover = expert and not self.in_control
        self.in_control = expert
        return Decision(expert_in_control=expert, labelled=True, takeover=takeover, attending=True,
                        cause=failed if takeover else 0)


def _positive(key: str, value: object) -> float:
    """`value` as a positive finite float, else a ConfigError naming `key`."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{key} must be a positive finite number, got {value!r}")
    return float(value)
