"""The protocol's steps, one function per pipeline stage (Algorithm 1): the expert and the
epoch's gate (make_expert, make_gate), D_BC (collect_seed_data), P fitted to the expert on it
(fit_gate), D_i and I_i (rollout_epoch),
D <- D u D_i (aggregate), N_{i+1} (train_novice, training_seed), tau (threshold_of)."""


from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from hgd.algorithms.critic import RiskCritic
from hgd.algorithms.gates import ExpertOnlyGate, Gate
from hgd.algorithms.methods import GateContext
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice, collect, derive_seed
from hgd.algorithms.threshold import ThresholdFit, fit_threshold
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.episodes import road
from hgd.evaluation.starts import RandomStarts
from hgd.experts.human import SimulatedHuman
from hgd.experts.permitted import PermittedFit, check_outside, fit_permitted
from hgd.experts.scripted import ScriptedExpert
from hgd.novice.ensemble import Ensemble, EnsembleConfig, TrainingReport
from hgd.protocol.config import ExpertSetup, MethodSetup
from hgd.world.config import WorldConfig
from hgd.world.observation import feature_ranges
from hgd.world.sim import WeaveSim

Progress = Callable[[int, int], None]


def make_expert(world: WorldConfig, setup: ExpertSetup) -> SimulatedHuman:
    if setup.is_person:
        raise ConfigError(f"expert kind {setup.kind!r} is a real person: their labels come from a real-time "
                          "session with their input device, not from a simulated expert")
    return SimulatedHuman(ScriptedExpert(world, setup.driver), setup.human, world.dt)


def make_gate(world: WorldConfig, method: MethodSetup, epoch: int, setup: ExpertSetup, *,
              novice: Novice | None = None, dataset: Records | None = None, history: Sequence[Records] = (),
              first_novice: Ensemble | None = None, seed_data: Records | None = None,
              critic: RiskCritic | None = None) -> Gate:
    """The gate of `method` in `epoch` (see hgd.algorithms.methods). A robot-gated method's gate also
    reads N_i (`novice`), the dataset D it was trained on, this method's rollouts of epochs 1..i-1,
    N_1 with D_BC (`first_novice`, `seed_data`) and the epoch's risk critic, as its needs say."""
    context = GateContext(world, setup.gate, method.schedule, epoch, method.robot, novice, dataset, tuple(history),
                          first_novice, seed_data, critic)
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


def rollout_epoch(
    world: WorldConfig, setup: ExpertSetup, method: MethodSetup, novice: Novice | None, epoch: int, *,
    labels: int, max_steps: int, seed: int, progress: Progress | None = None,
    starts: str = "nominal", start_set: EvalConfig | None = None,
    dataset: Records | None = None, history: Sequence[Records] = (), gate: Gate | None = None,
    first_novice: Ensemble | None = None, seed_data: Records | None = None, critic: RiskCritic | None = None,
) -> Records:
    """One epoch of data gathering with pi_i = gate ? expert : N_i. Returns every step taken
    (labelled rows are D_i, the doubts at takeover rows are I_i).

    starts "nominal": each road starts at a lane centre (the env's default); "random": a method
    whose novice drives (DAgger, HG-DAgger) starts road j, derive_seed(seed, epoch, j), from a
    random state in S that the expert recovers from (hgd.evaluation.starts.RandomStarts, S's
    settings from start_set); BC's expert-only epochs keep the nominal starts.

    dataset (D, what N_i was trained on), history (this method's rollouts of epochs 1..i-1),
    first_novice and seed_data (N_1, D_BC) and critic are read by the robot-gated methods' gates only
    (hgd.algorithms.methods: needs); `gate`, the epoch's gate already built by make_gate (a caller
    that reads it too), replaces building it here."""
    if epoch < 1:
        raise ConfigError(f"rollout epochs start at 1, got {epoch}")
    env = WeaveSim(world=world)
    if gate is None:
        gate = make_gate(world, method, epoch, setup, novice=novice, dataset=dataset, history=history,
                         first_novice=first_novice, seed_data=seed_data, critic=critic)
    episodes = None
    if starts == "random" and gate.needs_novice:
        episodes = RandomStarts(world, start_set or EvalConfig(), seed, epoch)
    return collect(env, make_expert(world, setup), gate, novice if gate.needs_novice else None,
                   labels=labels, max_steps=max_steps, seed=seed, epoch=epoch, progress=progress, episodes=episodes)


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
