"""The expert's burden in any rollout: how often, how long and how many times control changed hands.

Read from the Records columns expert_in_control, takeover, labelled, distance and the rollout
identity (epoch, rollout, road seed: a change of any starts a new rollout). A context switch is
a change of who is in control between two consecutive steps of the same rollout (a rollout's
first step is not a switch); an intervention is a maximal run of expert-controlled steps within
a rollout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hgd.algorithms.gates import cause_bit
from hgd.algorithms.records import Records
from hgd.errors import ConfigError


def burden(records: Records, dt: float) -> dict[str, Any]:
    """The expert's burden over `records` (steps of length dt seconds):

    steps, metres                 what was driven
    takeovers                     steps flagged as the expert taking control (Records.takeover)
    interventions                 runs of expert control (a run may begin at a rollout's first step)
    expert_steps, expert_time_s   steps (and seconds) with the expert in control
    expert_share                  expert_steps / steps (NaN without steps)
    labels                        labelled steps
    mean_intervention_s           expert_time_s / interventions (NaN without interventions)
    context_switches              changes of who is in control within a rollout
    context_switches_per_km       context_switches per 1000 m driven (NaN without distance)
    """
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"burden: dt must be a positive number of seconds, got {dt!r}")
    n = len(records)
    expert = np.asarray(records.expert_in_control, dtype=bool)
    same = np.ones(max(n - 1, 0), dtype=bool)
    if n > 1:
        same = (np.diff(records.epoch) == 0) & (np.diff(records.rollout) == 0) & (np.diff(records.seed) == 0)
    switches = int((expert[1:] != expert[:-1])[same].sum()) if n > 1 else 0
    starts = expert.copy()  # an intervention starts where the expert is in control and was not at the step before
    if n > 1:
        starts[1:] &= ~(expert[:-1] & same)
    interventions = int(starts.sum())
    expert_steps = int(expert.sum())
    metres = float(np.asarray(records.distance, dtype=np.float64).sum())
    return {
        "steps": n,
        "metres": metres,
        "takeovers": int(np.asarray(records.takeover, dtype=bool).sum()),
        "interventions": interventions,
        "expert_steps": expert_steps,
        "expert_time_s": expert_steps * float(dt),
        "expert_share": expert_steps / n if n else math.nan,
        "labels": int(np.asarray(records.labelled, dtype=bool).sum()),
        "mean_intervention_s": expert_steps * float(dt) / interventions if interventions else math.nan,
        "context_switches": switches,
        "context_switches_per_km": switches / (metres / 1000.0) if metres > 0 else math.nan,
    }


def takeovers_by_cause(records: Records, causes: tuple[str, ...]) -> dict[str, int]:
    """{cause: takeovers it caused} over `records` for each of `causes` (hgd.algorithms.gates.CAUSES):
    a takeover step counts under every cause in its mask (EnsembleDAgger's two tests may both fail)."""
    mask = np.asarray(records.cause)[np.asarray(records.takeover, dtype=bool)]
    return {c: int(((mask & cause_bit(c)) != 0).sum()) for c in causes}


def label_error(records: Records) -> float:
    """Mean |steering label - the ideal expert's steering| (rad) over the labelled steps that have both
    (NaN where none has)."""
    rows = np.asarray(records.labelled, dtype=bool)
    gap = np.abs(np.asarray(records.expert_action[rows, 0], np.float64) - records.ideal_action[rows, 0])
    gap = gap[np.isfinite(gap)]
    return float(gap.mean()) if gap.size else math.nan


TRAINING_KEYS = ("labels", "rows", "expert_share", "takeovers", "collisions", "departures", "metres")
BURDEN_KEYS = ("interventions", "expert_time_s", "mean_intervention_s", "context_switches_per_km")


def training_summary(records: Records, dt: float, causes: tuple[str, ...] = ()) -> dict[str, Any]:
    """A method's data-gathering rollouts in the report's training table: Records.summary's
    TRAINING_KEYS, burden's BURDEN_KEYS, label_error_rad (label_error) and takeovers_by_cause
    (for the method's `causes`)."""
    summary, load = records.summary(), burden(records, dt)
    return {**{k: summary[k] for k in TRAINING_KEYS}, **{k: load[k] for k in BURDEN_KEYS},
            "label_error_rad": label_error(records), "takeovers_by_cause": takeovers_by_cause(records, causes)}
