"""One method's epochs in process, each epoch its steps in EPOCH_STEPS's order (library users, the
benchmark and the tests run Algorithm 1 this way; the pipeline runs the same steps as stages, in
the same order, each reading what an earlier one wrote)."""


from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hgd.algorithms.methods import Artifact, Need
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.gates import Gate
from hgd.algorithms.threshold import ThresholdFit
from hgd.novice.ensemble import Ensemble, TrainingReport
from hgd.protocol.config import MethodSetup, RunConfig
from hgd.protocol.critic import critic_epoch
from hgd.protocol.steps import (
    EPOCH_STEPS,
    Progress,
    aggregate,
    fit_gate,
    make_gate,
    rollout_epoch,
    threshold_of,
    train_novice,
    training_seed,
)


@dataclass
class Epoch:
    """What epoch i of a method leaves: D_i and I_i (every step taken), D after it, N_{i+1}."""

    rollout: Records
    dataset: Records
    novice: Ensemble
    report: TrainingReport


class _Run:
    """One method's artifacts so far by (artifact, epoch), epoch 0 the shared D_BC and N_1 (the
    in-process twin of the pipeline's folders), and the step functions that add to them."""

    def __init__(self, run: RunConfig, method: MethodSetup, made: dict[tuple[Artifact, int], Any], *,
                 gate: Gate | None = None, progress: Progress | None = None) -> None:
        self.run, self.method, self.made = run, method, made
        self.entry = get_method(method.name)
        self.gate, self.progress = gate, progress  # a gate given is the epoch's (no critic step, no gate built)
        self.episodes: list[Records] = []  # the critic's novice-only episodes of each epoch so far
        self.reports: dict[int, TrainingReport] = {}

    def load(self, artifact: Artifact, method: str | None, epoch: int) -> Any:
        return self.made[artifact, epoch]

    def critic(self, i: int) -> None:
        if self.gate is not None or Need.CRITIC not in self.entry.needs:
            return
        made = critic_epoch(self.run.world, self.method.name, self.method.robot, self.made[Artifact.NOVICE, i - 1], i,
                            self.run.seed, seed_data=self.made[Artifact.DATASET, 0],
                            history=[self.made[Artifact.ROLLOUT, j] for j in range(1, i)],
                            earlier_episodes=self.episodes, previous=self.made.get((Artifact.CRITIC, i - 1)),
                            starts=self.run.protocol.starts, start_set=self.run.start_set)
        self.made[Artifact.CRITIC, i] = made.critic
        self.episodes.append(made.episodes)

    def rollout(self, i: int) -> None:
        if (Artifact.ROLLOUT, i) in self.made:  # given (a person's session's records)
            return
        gate = self.gate
        if gate is None:
            inputs = {need: need.gather(self.method.name, i, self.load) for need in self.entry.needs}
            gate = make_gate(self.run.world, self.run.expert, self.method, i, inputs)
        self.made[Artifact.ROLLOUT, i] = rollout_epoch(self.run, gate, self.made[Artifact.NOVICE, i - 1], i,
                                                       progress=self.progress)

    def aggregate(self, i: int) -> None:
        self.made[Artifact.DATASET, i] = aggregate([self.made[Artifact.DATASET, i - 1], self.made[Artifact.ROLLOUT, i]])

    def train(self, i: int) -> None:
        config = dataclasses.replace(self.run.novice, seed=training_seed(self.run.seed, self.method.name, i))
        self.made[Artifact.NOVICE, i], self.reports[i] = train_novice(self.made[Artifact.DATASET, i], config,
                                                                      world=self.run.world)

    def epoch(self, i: int) -> Epoch:
        """Epoch i: each step of EPOCH_STEPS in order."""
        for step in EPOCH_STEPS:
            getattr(self, step)(i)
        m = self.made
        return Epoch(m[Artifact.ROLLOUT, i], m[Artifact.DATASET, i], m[Artifact.NOVICE, i], self.reports[i])


def run_epoch(run: RunConfig, method: MethodSetup, gate: Gate | None, novice: Ensemble, dataset: Records, epoch: int, *,
              rollout: Records | None = None, progress: Progress | None = None) -> Epoch:
    """Epoch i of Algorithm 1 with the epoch's gate (make_gate): roll out pi_i = gate ? expert : N_i (or
    take `rollout`, a person's session's records; then `gate` may be None), D <- D u D_i, N_{i+1} <- fit
    on D with the epoch's ensemble seed."""
    made: dict[tuple[Artifact, int], Any] = {(Artifact.NOVICE, epoch - 1): novice, (Artifact.DATASET, epoch - 1): dataset}
    if rollout is not None:
        made[Artifact.ROLLOUT, epoch] = rollout
    return _Run(run, method, made, gate=gate, progress=progress).epoch(epoch)


@dataclass
class MethodRun:
    method: str
    novices: list[Ensemble]  # N_1 .. N_{K+1}
    label_counts: list[int]  # |D| each novice was trained on
    rollouts: list[Records]  # every step of epochs 1..K
    threshold: ThresholdFit | None
    timings: dict[str, float]


def run_method(run: RunConfig, method: MethodSetup, seed_data: Records, first_novice: Ensemble, *,
               on_epoch: Callable[[int, Epoch], None] | None = None) -> MethodRun:
    """Algorithm 1 for one method: epochs 1..K from the shared N_1 (trained on D_BC), each its
    EPOCH_STEPS (the critic where the method's gate needs one, the rollout with the gate built from
    the method's needs, the aggregate, the training), the human gate's P fitted to the expert on
    D_BC first (fit_gate, as the pipeline's permitted stage; a person's setup keeps its own);
    on_epoch(i, epoch) sees each epoch's result (to persist it)."""
    if not run.expert.is_person:
        run = dataclasses.replace(run, expert=dataclasses.replace(run.expert, gate=fit_gate(run.world, run.expert,
                                                                                             seed_data).gate))
    state = _Run(run, method, {(Artifact.NOVICE, 0): first_novice, (Artifact.DATASET, 0): seed_data})
    timings = {"epoch_s": 0.0}
    for i in range(1, run.protocol.epochs + 1):
        t0 = time.perf_counter()
        result = state.epoch(i)
        timings["epoch_s"] += time.perf_counter() - t0
        if on_epoch is not None:
            on_epoch(i, result)
    epochs = range(1, run.protocol.epochs + 1)
    made = state.made
    rollouts = [made[Artifact.ROLLOUT, i] for i in epochs]
    return MethodRun(method.name, [made[Artifact.NOVICE, i] for i in (0, *epochs)],
                     [made[Artifact.DATASET, i].n_labels for i in (0, *epochs)], rollouts,
                     threshold_of(method, rollouts), timings)
