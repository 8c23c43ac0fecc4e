"""ThriftyDAgger's gate as in its reference code (Hoque et al. 2021; ryanhoque/thriftydagger,
thrifty/algos/thriftydagger.py, the collection loop of `thrifty`), line by line:

- novice mode, each step: the novice's doubt d(o) and the critic's Q_R(o, pi_N(o)) go to the
  epoch's estimates; the expert takes over if d(o) > novelty (cause novelty), else if
  Q_R(o, pi_N(o)) < risk_takeover (cause risk); otherwise the novice acts;
- expert mode (from the takeover step itself): the expert acts and the step is labelled; if
  ||pi_N(o) - pi_H(o)||^2 < agreement and Q_R(o, pi_N(o)) > risk_handback, control returns to the
  novice from the next step (the hand-back step is the expert's, labelled);
- after every episode, once the epoch has more than refit_after estimates, with i = int((1 - alpha) n):
  novelty = sorted(doubts)[i], risk_takeover = sorted(Q_R, descending)[i], risk_handback =
  sorted(Q_R)[int(n / 2)] (the reference's switch2human_thresh, switch2human_thresh2 and
  switch2robot_thresh2, thriftydagger.py:444-450); estimates restart each epoch, the thresholds carry
  over. The reference's episode is at most 175 steps (MAX_EP_LEN, run_thriftydagger.py:167) and it
  refits after each, also after the last one an iteration's step budget cuts (the refit follows the
  inner loop whatever ended it); a road here is 2,000+ steps, so its episode is a segment of
  success_horizon = 175 steps of a road, counted from the road's start (the segments the critic's
  successes are judged over, hgd.algorithms.critic): the gate refits after every 175th step of a
  road and at the road's end (its last, shorter segment), estimates and refits counted across the
  epoch's roads.
- first values: novelty is the (1 - alpha) order statistic of N_1's doubt on held-out D_BC,
  agreement the mean ||pi_N - label||^2 of N_1 over D_BC's training rows (fixed for the run, as in
  the reference), the risk thresholds the reference's a priori 0.48 and 0.495.

Epoch i's gate starts from the thresholds its earlier epochs ended with: `replay` recomputes them
from those epochs' records (their doubt and safety columns at the novice-mode steps), refitting
after each segment exactly as the gate did (the estimates are kept in float32, as recorded).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hgd.algorithms.critic import RiskCritic
from hgd.algorithms.gates import Decision, cause_bit
from hgd.algorithms.records import Records
from hgd.algorithms.robot import RobotGateConfig, held_out, upper_quantile
from hgd.world.layout import Layout

if TYPE_CHECKING:
    from hgd.novice.ensemble import Ensemble

NOVELTY, RISK = cause_bit("novelty"), cause_bit("risk")


@dataclass(frozen=True)
class Thresholds:
    novelty: float  # take over where the doubt is above (switch2human_thresh)
    risk_takeover: float  # take over where Q_R is below (switch2human_thresh2)
    risk_handback: float  # hand back only where Q_R is above (switch2robot_thresh2)
    agreement: float  # hand back only where ||pi_N - pi_H||^2 is below (switch2robot_thresh)


def first_thresholds(first_novice: Ensemble, seed_data: Records, config: RobotGateConfig) -> Thresholds:
    """The thresholds before the first episode, from N_1 on D_BC (robot.held_out) and the config."""
    h = held_out(first_novice, seed_data)
    agreement = config.agreement_tolerance
    if agreement is None:
        agreement = float(np.mean(h.train_squared))
    return Thresholds(upper_quantile(h.doubts, config.alpha), config.risk_takeover, config.risk_handback, agreement)


def refit(thresholds: Thresholds, doubts: np.ndarray, safeties: np.ndarray, config: RobotGateConfig) -> Thresholds:
    """The reference's refit after an episode, from the epoch's estimates so far (unchanged while
    there are at most refit_after)."""
    n = len(doubts)
    if n <= config.refit_after:
        return thresholds
    i = int((1 - config.alpha) * n)
    ranked = np.sort(np.asarray(safeties, np.float32))
    return replace(thresholds, novelty=float(np.sort(np.asarray(doubts, np.float32))[i]),
                   risk_takeover=float(ranked[::-1][i]), risk_handback=float(ranked[int(0.5 * n)]))


def segment_ends(records: Records, horizon: int) -> np.ndarray:
    """The row counts after which the gate refits: the end of every `horizon`-step segment of each
    rollout, counted from its start, and each rollout's end (exclusive row indices, in order)."""
    starts = records.rollout_starts()
    ends: list[int] = []
    for start, stop in zip(starts[:-1].tolist(), starts[1:].tolist()):
        ends.extend(range(start + horizon, stop, horizon))
        ends.append(stop)
    return np.array(ends, dtype=np.int64)


def novice_mode(records: Records) -> np.ndarray:
    """The steps the gate met in novice mode (each of which it added to its estimates): those the
    novice drove and the takeover steps."""
    return ~records.expert_in_control | records.takeover


def replay(start: Thresholds, history: Sequence[Records], config: RobotGateConfig) -> Thresholds:
    """The thresholds after the epochs `history` (in order), each refit after every segment as the gate does."""
    thresholds = start
    for records in history:
        mode = novice_mode(records)
        for end in segment_ends(records, config.success_horizon):
            rows = mode[:end]
            thresholds = refit(thresholds, records.doubt[:end][rows], records.safety[:end][rows], config)
    return thresholds


def threshold_refits(records: Records, config: RobotGateConfig) -> int:
    """How many times the gate refit its thresholds over one epoch's `records` (the segment ends at
    which the epoch had more than refit_after estimates), the last segment's end included."""
    seen = np.cumsum(novice_mode(records))
    return int(sum(int(seen[end - 1]) > config.refit_after for end in segment_ends(records, config.success_horizon)))


class ThriftyDAggerGate:
    """ThriftyDAgger's switching rule (module docstring) with the epoch's critic Q_R and thresholds."""

    needs_novice = True

    def __init__(self, thresholds: Thresholds, critic: RiskCritic, config: RobotGateConfig) -> None:
        self.thresholds, self.critic, self.config = thresholds, critic, config
        self._doubts: list[np.float32] = []
        self._safeties: list[np.float32] = []
        self.in_control = False
        self._step: tuple | None = None
        self._t = 0  # steps of the road so far
        self.refits = 0  # refits made in this epoch (threshold_refits counts them from the records)

    @classmethod
    def from_data(cls, first_novice: Ensemble, seed_data: Records, history: Sequence[Records], critic: RiskCritic,
                  config: RobotGateConfig) -> ThriftyDAggerGate:
        """Epoch i's gate: N_1 and D_BC (the first thresholds), this method's rollouts of epochs
        1 .. i-1 (`history`, replayed) and the epoch's critic."""
        return cls(replay(first_thresholds(first_novice, seed_data, config), history, config), critic, config)

    def reset(self, seed: int) -> None:
        """A new road: the thresholds are refit on the epoch's estimates so far where the last road's
        final segment was shorter than success_horizon (a full one was refit at its last step)."""
        if self._t % self.config.success_horizon:
            self._refit()
        self.in_control = False
        self._step = None
        self._t = 0

    def _refit(self) -> None:
        if len(self._doubts) > self.config.refit_after:
            self.refits += 1
        self.thresholds = refit(self.thresholds, np.array(self._doubts), np.array(self._safeties), self.config)

    def decide(self, state: tuple[float, float, float, float], layout: Layout) -> Decision:
        decision = self._decide()
        self._t += 1
        if self._t % self.config.success_horizon == 0:  # a segment's last step: refit for the next
            self._refit()
        return decision

    def observe(self, obs: np.ndarray, novice_action: Sequence[float], doubt: float,
                expert_action: Sequence[float]) -> None:
        self._step = (obs, novice_action, doubt, expert_action)

    def _decide(self) -> Decision:
        if self._step is None:
            raise RuntimeError("ThriftyDAggerGate.decide needs observe(...) first at every step")
        obs, novice_action, doubt, expert_action = self._step
        self._step = None
        t = self.thresholds
        safety = self.critic.safety_one(obs, novice_action)
        cause = 0
        if not self.in_control:
            self._doubts.append(np.float32(doubt))
            self._safeties.append(np.float32(safety))
            if not doubt <= t.novelty:  # a NaN doubt is novel
                cause = NOVELTY
            elif not safety >= t.risk_takeover:  # a NaN estimate is risky
                cause = RISK
            else:
                return Decision(expert_in_control=False, labelled=False, takeover=False, attending=False, safety=safety)
            self.in_control = True
        steer, speed = float(novice_action[0]) - float(expert_action[0]), float(novice_action[1]) - float(expert_action[1])
        if steer * steer + speed * speed < t.agreement and safety > t.risk_handback:  # ||pi_N - pi_H||^2
            self.in_control = False  # the novice drives from the next step; this one is the expert's
        return Decision(expert_in_control=True, labelled=True, takeover=cause != 0, attending=True, cause=cause,
                        safety=safety)
