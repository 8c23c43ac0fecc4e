"""The paper's protocol as one function per pipeline stage (Algorithm 1).

seed        D_BC: the expert drives alone                      collect_seed_data
train       N_i <- ensemble fit on the aggregate               train_novice
rollout     D_i, I_i with method's gate and N_i               rollout_epoch
aggregate   D <- D_BC u D_1 u ... u D_i                        aggregate
threshold   tau <- mean of the final 25 % of I                 fit_threshold

Every function takes plain dataclasses and arrays and returns records, models or
numbers: no paths, no Hydra, no tracking. run_method chains one method's epochs in
process (the benchmark and the tests use it; the pipeline runs the same functions as stages).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hgd.algorithms.gates import METHODS, CoinFlipGate, ExpertOnlyGate, Gate, HumanGatedGate
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice, collect, derive_seed
from hgd.algorithms.schedules import BetaSchedule, ExponentialSchedule
from hgd.algorithms.threshold import ThresholdFit, fit_threshold
from hgd.errors import ConfigError, DataError
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig, SimulatedHuman, human_preset
from hgd.experts.person import PERSON_KINDS, JoystickConfig, KeyboardConfig, default_input
from hgd.experts.scripted import ExpertConfig, ScriptedExpert
from hgd.novice.ensemble import Ensemble, EnsembleConfig, TrainingReport
from hgd.world.config import WorldConfig
from hgd.world.env import WeaveEnv

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class ExpertSetup:
    """Who labels: pi_H, the simulated person around it (a preset or explicit), their gate;
    or (kind keyboard | joystick) a real person at that device, mapped by `input`."""

    preset: str = "human"
    human: HumanConfig | None = None  # overrides the preset when given
    driver: ExpertConfig = field(default_factory=ExpertConfig)
    gate: GateConfig = field(default_factory=GateConfig)
    kind: str = "simulated"  # simulated | keyboard | joystick
    input: KeyboardConfig | JoystickConfig | None = None  # a person's device mapping (default: the kind's)

    def __post_init__(self) -> None:
        if self.kind not in ("simulated", *PERSON_KINDS):
            raise ConfigError(f"unknown expert.kind {self.kind!r} (known: simulated, {', '.join(PERSON_KINDS)})")
        if self.kind in PERSON_KINDS:
            if self.input is None:
                object.__setattr__(self, "input", default_input(self.kind))
            elif type(self.input) is not type(default_input(self.kind)):
                raise ConfigError(f"expert.kind {self.kind!r} needs a {type(default_input(self.kind)).__name__} "
                                  f"as expert.input, got {type(self.input).__name__}")

    def human_config(self) -> HumanConfig:
        return self.human if self.human is not None else human_preset(self.preset)


@dataclass(frozen=True)
class MethodSetup:
    name: str
    schedule: BetaSchedule = field(default_factory=ExponentialSchedule)  # used by dagger only

    def __post_init__(self) -> None:
        if self.name not in METHODS:
            raise ConfigError(f"unknown method {self.name!r} (known: {', '.join(METHODS)})")


@dataclass(frozen=True)
class ProtocolConfig:
    seed_labels: int = 10_000  # |D_BC|
    epochs: int = 5  # K
    labels_per_epoch: int = 2_000
    max_steps_per_epoch: int = 40_000  # bounds HG-DAgger epochs whose novice rarely needs help
    max_seed_steps: int = 200_000

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            minimum = 1 if f.name in ("seed_labels", "epochs", "max_seed_steps", "max_steps_per_epoch") else 0
            if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
                raise ConfigError(f"protocol.{f.name} must be an integer >= {minimum}, got {value!r}")


def make_expert(world: WorldConfig, setup: ExpertSetup) -> SimulatedHuman:
    if setup.kind != "simulated":
        raise ConfigError(f"expert.kind={setup.kind} is a real person: their data is collected in a real-time "
                          "session (hgd.interactive.collect_with_person; `python -m pipeline.collect` or the "
                          "rollout stage), not by a simulated expert")
    return SimulatedHuman(ScriptedExpert(world, setup.driver), setup.human_config(), world.dt)


def make_gate(world: WorldConfig, method: MethodSetup, epoch: int, setup: ExpertSetup) -> Gate:
    if method.name == "bc":
        return ExpertOnlyGate()
    if method.name == "dagger":
        return CoinFlipGate(method.schedule(epoch))
    return HumanGatedGate(world, setup.gate)


def collect_seed_data(
    world: WorldConfig, setup: ExpertSetup, labels: int, seed: int, *, max_steps: int = 200_000,
    progress: Progress | None = None,
) -> Records:
    """D_BC: `labels` expert labels from expert-only driving (epoch 0)."""
    env = WeaveEnv(world=world)
    return collect(env, make_expert(world, setup), ExpertOnlyGate(), None, labels=labels, max_steps=max_steps,
                   seed=seed, epoch=0, progress=progress)


def rollout_epoch(
    world: WorldConfig, setup: ExpertSetup, method: MethodSetup, novice: Novice | None, epoch: int, *,
    labels: int, max_steps: int, seed: int, progress: Progress | None = None,
) -> Records:
    """One epoch of data gathering with pi_i = gate ? expert : N_i. Returns every step taken
    (labelled rows are D_i, the doubts at takeover rows are I_i)."""
    if epoch < 1:
        raise ConfigError(f"rollout epochs start at 1, got {epoch}")
    env = WeaveEnv(world=world)
    gate = make_gate(world, method, epoch, setup)
    return collect(env, make_expert(world, setup), gate, novice if gate.needs_novice else None,
                   labels=labels, max_steps=max_steps, seed=seed, epoch=epoch, progress=progress)


def aggregate(parts: Sequence[Records]) -> Records:
    """D = the union of the labelled rows of every part, in order."""
    if not parts:
        raise DataError("aggregate needs at least one dataset (D_BC)")
    return Records.concatenate([p.labelled_only() for p in parts])


def train_novice(
    dataset: Records, config: EnsembleConfig, progress: Callable[[int, float], None] | None = None
) -> tuple[Ensemble, TrainingReport]:
    observations, labels = dataset.training_arrays()
    return Ensemble.fit(observations, labels, config, progress=progress)


def training_seed(seed: int, method: str | None, epoch: int) -> int:
    """The ensemble seed for N_{epoch+1} of a method (N_1, shared, has method None)."""
    return derive_seed(seed, 0 if method is None else 1 + METHODS.index(method), epoch) % (2**31)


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
) -> MethodRun:
    """Epochs 1..K of one method from the shared N_1 (trained on D_BC)."""
    timings = {"rollout_s": 0.0, "train_s": 0.0}
    novices, parts, rollouts = [first_novice], [seed_data], []
    counts = [seed_data.n_labels]
    for epoch in range(1, protocol.epochs + 1):
        t0 = time.perf_counter()
        records = rollout_epoch(world, setup, method, novices[-1], epoch, labels=protocol.labels_per_epoch,
                                max_steps=protocol.max_steps_per_epoch, seed=seed)
        t1 = time.perf_counter()
        rollouts.append(records)
        parts.append(records)
        dataset = aggregate(parts)
        config = dataclasses.replace(ensemble, seed=training_seed(seed, method.name, epoch))
        novice, _ = train_novice(dataset, config)
        timings["rollout_s"] += t1 - t0
        timings["train_s"] += time.perf_counter() - t1
        novices.append(novice)
        counts.append(dataset.n_labels)
    threshold = None
    if method.name == "hgdagger":
        log = Records.concatenate(rollouts).interventions()
        threshold = fit_threshold(log) if log.size else None
    return MethodRun(method.name, novices, counts, rollouts, threshold, timings)


def interventions_per_metre(records: Records) -> float:
    metres = float(records.distance.sum(dtype="float64"))
    return int(records.takeover.sum()) / metres if metres > 0 else math.nan
