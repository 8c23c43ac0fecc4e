"""The protocol's steps, one function per pipeline stage (Algorithm 1): the expert and the
epoch's gate (make_expert, make_gate), D_BC (collect_seed_data), P fitted to the expert on it
(fit_gate), D_i and I_i (rollout_epoch),
D <- D u D_i (aggregate), N_{i+1} (train_novice, training_seed), tau (threshold_of)."""


from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from hgd.algorithms.gates import ExpertOnlyGate, Gate
from hgd.algorithms.methods import GateContext, Need
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice, collect, derive_seed
from hgd.algorithms.threshold import ThresholdFit, fit_threshold
from hgd.errors import ConfigError, DataError
from hgd.evaluation.episodes import road
from hgd.evaluation.starts import RandomStarts
from hgd.experts.human import SimulatedHuman
from hgd.experts.permitted import PermittedFit, check_outside, fit_permitted
from hgd.experts.scripted import ScriptedExpert
from hgd.novice.ensemble import Ensemble, EnsembleConfig, TrainingReport
from hgd.protocol.config import ExpertSetup, MethodSetup, RunConfig
from hgd.world.config import WorldConfig
from hgd.world.observation import feature_ranges
from hgd.world.sim import WeaveSim

Progress = Callable[[int, int], None]
# epoch i's steps in order (Algorithm 1: the critic before the rollout it gates); the stage table's
# per-epoch stages (pipeline.stages) and the in-process loop (hgd.protocol.loop) both follow it
EPOCH_STEPS = ("critic", "rollout", "aggregate", "train")


def make_expert(world: WorldConfig, setup: ExpertSetup) -> SimulatedHuman:
    if setup.is_person:
        raise ConfigError(f"expert kind {setup.kind!r} is a real person: their labels come from a real-time "
                          "session with their input device, not from a simulated expert")
    return SimulatedHuman(ScriptedExpert(world, setup.driver), setup.human, world.dt)


def make_gate(world: WorldConfig, setup: ExpertSetup, method: MethodSetup, epoch: int,
              inputs: Mapping[Need, Any] | None = None, *, human: Callable[[], Gate] | None = None) -> Gate:
    """The gate of `method` in `epoch` (see hgd.algorithms.methods): `inputs` holds what its needs name
    (Need -> value, e.g. Need.HISTORY: this method's rollouts of epochs 1..i-1); `human`, the gate of a
    real person's own takeovers, replaces the simulated human's (HG-DAgger's gate reads it)."""
    context = GateContext(world, setup.gate, method.schedule, epoch, method.robot, dict(inputs or {}), human)
    return get_method(method.name).make_gate(context)


def collect_seed_data(
    world: WorldConfig, setup: ExpertSetup, labels: int, seed: int, *, max_steps: int = 200_000,
    progress: Progress | None = None,
) -> Records:
    """D_BC: `labels` expert labels from expert-only driving (epoch 0)."""
    env = WeaveSim(world=world)
    return collect(env, make_expert(world, setup), ExpertOnlyGate(), None, labels=labels, max_steps=max_steps,
                   seed=seed, epoch=0, progress=progress)


def fit_gate(world: WorldConfig, setup: ExpertSetup, seed_data: Records, where: str = "") -> PermittedFit:
    """P fitted to the expert's own driving on D_BC (hgd.experts.permitted: the limits of setup.gate left
    unset), refused (ConfigError naming the limits, `where` before the message) where more than 0.1 % of
    those steps lie outside it. The fit's gate replaces setup.gate for the method's rollouts."""
    roads = {s: road(world, s) for s in dict.fromkeys(seed_data.seed.tolist())}
    fit = fit_permitted(world, setup.gate, seed_data.state, [roads[s] for s in seed_data.seed.tolist()])
    check_outside(fit, where)
    return fit


def rollout_epoch(run: RunConfig, gate: Gate, novice: Novice | None, epoch: int, *,
                  progress: Progress | None = None) -> Records:
    """One epoch of data gathering with pi_i = gate ? expert : N_i, the epoch's gate built by make_gate.
    Returns every step taken (labelled rows are D_i, the doubts at takeover rows are I_i).

    protocol.starts "nominal": each road starts at a lane centre (the env's default); "random": a gate
    whose novice drives (DAgger, HG-DAgger, the robot-gated) starts road j, derive_seed(seed, epoch, j),
    from a random state in S that the expert recovers from (hgd.evaluation.starts.RandomStarts, S's
    settings from run.start_set); BC's expert-only epochs keep the nominal starts."""
    if epoch < 1:
        raise ConfigError(f"rollout epochs start at 1, got {epoch}")
    world, protocol = run.world, run.protocol
    episodes = None
    if protocol.starts == "random" and gate.needs_novice:
        episodes = RandomStarts(world, run.start_set, run.seed, epoch)
    return collect(WeaveSim(world=world), make_expert(world, run.expert), gate, novice if gate.needs_novice else None,
                   labels=protocol.labels_per_epoch, max_steps=protocol.max_steps_per_epoch, seed=run.seed, epoch=epoch,
                   progress=progress, episodes=episodes)


def aggregate(parts: Sequence[Records]) -> Records:
    """D = the union of the labelled rows of every part, in order."""
    if not parts:
        raise DataError("aggregate needs at least one dataset (D_BC)")
    return Records.concatenate([p.labelled_only() for p in parts])


def train_novice(
    dataset: Records, config: EnsembleConfig, progress: Callable[[int, float], None] | None = None, *,
    world: WorldConfig,
) -> tuple[Ensemble, TrainingReport]:
    """N <- fit on D's labelled rows, each observation feature scaled by its physical range in `world`
    (hgd.world.observation.feature_ranges; Ensemble.fit's obs_range), not by its spread in D."""
    observations, labels = dataset.training_arrays()
    return Ensemble.fit(observations, labels, config, progress=progress, obs_range=feature_ranges(world))


def training_seed(seed: int, method: str | None, epoch: int) -> int:
    """The ensemble seed for N_{epoch+1} of a method (N_1, shared, has method None)."""
    return derive_seed(seed, 0 if method is None else get_method(method).stream, epoch) % (2**31)


def threshold_of(method: MethodSetup, rollouts: Sequence[Records]) -> ThresholdFit | None:
    """tau from the method's intervention log (Eq. 4): None for a method that does not fit one,
    or when its gate never fired (an empty log has no tau)."""
    if not get_method(method.name).fits_tau:
        return None
    log = Records.concatenate(list(rollouts)).interventions() if rollouts else None
    return fit_threshold(log) if log is not None and log.size else None


def interventions_per_metre(records: Records) -> float:
    metres = float(records.distance.sum(dtype="float64"))
    return int(records.takeover.sum()) / metres if metres > 0 else math.nan
