"""One method's epochs in process, as a loop over run_epoch (library users, the benchmark and the
tests run Algorithm 1 this way; the pipeline runs the same steps as stages)."""


from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from hgd.algorithms.critic import RiskCritic
from hgd.algorithms.methods import Need
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.threshold import ThresholdFit
from hgd.evaluation.config import EvalConfig
from hgd.novice.ensemble import Ensemble, EnsembleConfig, TrainingReport
from hgd.protocol.config import ExpertSetup, MethodSetup, ProtocolConfig
from hgd.protocol.critic import critic_epoch
from hgd.protocol.steps import (
    Progress,
    aggregate,
    fit_gate,
    rollout_epoch,
    threshold_of,
    train_novice,
    training_seed,
)
from hgd.world.config import WorldConfig


@dataclass
class Epoch:
    """What epoch i of a method leaves: D_i and I_i (every step taken), D after it, N_{i+1}."""

    rollout: Records
    dataset: Records
    novice: Ensemble
    report: TrainingReport


def run_epoch(
    world: WorldConfig, setup: ExpertSetup, method: MethodSetup, protocol: ProtocolConfig, ensemble: EnsembleConfig,
    novice: Ensemble, dataset: Records, epoch: int, seed: int, *, rollout: Records | None = None,
    progress: Progress | None = None, history: Sequence[Records] = (), start_set: EvalConfig | None = None,
    first_novice: Ensemble | None = None, seed_data: Records | None = None, critic: RiskCritic | None = None,
) -> Epoch:
    """Epoch i of Algorithm 1: roll out pi_i = gate ? expert : N_i (or take `rollout`, a person's
    session's records), D <- D u D_i, N_{i+1} <- fit on D with the epoch's ensemble seed.
    history: this method's rollouts of epochs 1..i-1; first_novice, seed_data: N_1 and D_BC; critic:
    the epoch's risk critic (each read by the robot-gated gates that need them); start_set: S's
    settings for protocol.starts = random (the evaluation config's)."""
    if rollout is None:
        rollout = rollout_epoch(world, setup, method, novice, epoch, labels=protocol.labels_per_epoch, starts=protocol.starts,
                                max_steps=protocol.max_steps_per_epoch, seed=seed, progress=progress,
                                dataset=dataset, history=history, start_set=start_set, first_novice=first_novice,
                                seed_data=seed_data, critic=critic)
    dataset = aggregate([dataset, rollout])
    config = dataclasses.replace(ensemble, seed=training_seed(seed, method.name, epoch))
    trained, report = train_novice(dataset, config, world=world)
    return Epoch(rollout, dataset, trained, report)


@dataclass
class MethodRun:
    method: str
    novices: list[Ensemble]  # N_1 .. N_{K+1}
    label_counts: list[int]  # |D| each novice was trained on
    rollouts: list[Records]  # every step of epochs 1..K
    threshold: ThresholdFit | None
    timings: dict[str, float]


def run_method(
    world: WorldConfig, setup: ExpertSetup, method: MethodSetup, protocol: ProtocolConfig, ensemble: EnsembleConfig,
    seed_data: Records, first_novice: Ensemble, seed: int,
    on_epoch: Callable[[int, Epoch], None] | None = None, start_set: EvalConfig | None = None,
) -> MethodRun:
    """Algorithm 1 for one method: epochs 1..K from the shared N_1 (trained on D_BC), as a loop
    over run_epoch, the human gate's P fitted to the expert on D_BC first (fit_gate, as the pipeline's
    permitted stage; a person's setup keeps its own); on_epoch(i, epoch) sees each epoch's result (to
    persist it); start_set: S's settings for protocol.starts = random."""
    if not setup.is_person:
        setup = dataclasses.replace(setup, gate=fit_gate(world, setup, seed_data).gate)
    timings = {"epoch_s": 0.0}
    novices, rollouts, counts = [first_novice], [], [seed_data.n_labels]
    dataset = seed_data
    critic, episodes = None, []  # ThriftyDAgger's risk critic and its novice-only episodes so far
    for i in range(1, protocol.epochs + 1):
        t0 = time.perf_counter()
        if Need.CRITIC in get_method(method.name).needs:
            made = critic_epoch(world, method.name, method.robot, novices[-1], i, seed, seed_data=seed_data,
                                history=rollouts, earlier_episodes=episodes, previous=critic, starts=protocol.starts,
                                start_set=start_set)
            critic = made.critic
            episodes.append(made.episodes)
        result = run_epoch(world, setup, method, protocol, ensemble, novices[-1], dataset, i, seed,
                           history=tuple(rollouts), start_set=start_set, first_novice=first_novice,
                           seed_data=seed_data, critic=critic)
        timings["epoch_s"] += time.perf_counter() - t0
        dataset = result.dataset
        rollouts.append(result.rollout)
        novices.append(result.novice)
        counts.append(dataset.n_labels)
        if on_epoch is not None:
            on_epoch(i, result)
    return MethodRun(method.name, novices, counts, rollouts, threshold_of(method, rollouts), timings)
