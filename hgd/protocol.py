"""The paper's protocol as one function per pipeline stage (Algorithm 1).

seed        D_BC: the expert drives alone                      collect_seed_data
train       N_i <- ensemble fit on the aggregate               train_novice
rollout     D_i, I_i with method's gate and N_i               rollout_epoch
aggregate   D <- D_BC u D_1 u ... u D_i                        aggregate
threshold   tau <- mean of the final 25 % of I                 fit_threshold

Every function takes plain dataclasses and arrays and returns records, models or
numbers: no paths, no Hydra, no tracking. run_method chains one method's epochs in
process as a loop over run_epoch (library users, the benchmark and the tests use it); the
pipeline's stages (one per process under DVC, in process in a sweep job or a person's epochs)
run the same pieces.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hgd.algorithms.gates import ExpertOnlyGate, Gate, RobotGateConfig
from hgd.algorithms.methods import GateContext
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice, collect, derive_seed
from hgd.algorithms.schedules import BetaSchedule, ExponentialSchedule
from hgd.algorithms.threshold import ThresholdFit, fit_threshold
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.starts import RandomStarts
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig, SimulatedHuman, human_preset
from hgd.experts.scripted import ExpertConfig, ScriptedExpert
from hgd.novice.ensemble import Ensemble, EnsembleConfig, TrainingReport
from hgd.person.config import PERSON_KINDS, JoystickConfig, KeyboardConfig, default_input
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim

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
    robot: RobotGateConfig = field(default_factory=RobotGateConfig)  # used by ensembledagger, thriftydagger only

    def __post_init__(self) -> None:
        get_method(self.name)  # refuses an unknown name, listing the known ones


@dataclass(frozen=True)
class ProtocolConfig:
    seed_labels: int = 10_000  # |D_BC|
    epochs: int = 5  # K
    labels_per_epoch: int = 2_000
    max_steps_per_epoch: int = 40_000  # bounds HG-DAgger epochs whose novice rarely needs help
    max_seed_steps: int = 200_000
    seeds: tuple[int, ...] = (1, 2, 3, 4, 5)  # training seeds: the whole protocol runs once for each
    starts: str = "nominal"  # training rollouts of DAgger and HG-DAgger: nominal (lane centre) | random (in S)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name in ("seeds", "starts"):
                continue
            value = getattr(self, f.name)
            minimum = 1 if f.name in ("seed_labels", "epochs", "max_seed_steps", "max_steps_per_epoch") else 0
            if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
                raise ConfigError(f"protocol.{f.name} must be an integer >= {minimum}, got {value!r}")
        seeds = list(self.seeds)
        if not seeds:
            raise ConfigError("protocol.seeds must list at least one training seed, got []")
        bad = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int) or s < 0]
        if bad:
            raise ConfigError(f"protocol.seeds must be non-negative integers, got {bad[0]!r} in {seeds}")
        twice = sorted({s for s in seeds if seeds.count(s) > 1})
        if twice:
            raise ConfigError(f"protocol.seeds lists {', '.join(map(str, twice))} more than once: {seeds}")
        object.__setattr__(self, "seeds", tuple(seeds))
        if self.starts not in ("nominal", "random"):
            raise ConfigError(f"protocol.starts must be nominal or random, got {self.starts!r}")


def make_expert(world: WorldConfig, setup: ExpertSetup) -> SimulatedHuman:
    if setup.kind != "simulated":
        raise ConfigError(f"expert kind {setup.kind!r} is a real person: their labels come from a real-time "
                          "session with their input device, not from a simulated expert")
    return SimulatedHuman(ScriptedExpert(world, setup.driver), setup.human_config(), world.dt)


def make_gate(world: WorldConfig, method: MethodSetup, epoch: int, setup: ExpertSetup, *,
              novice: Novice | None = None, dataset: Records | None = None, history: Sequence[Records] = ()) -> Gate:
    """The gate of `method` in `epoch` (see hgd.algorithms.methods). A robot-gated method's gate also
    reads N_i (`novice`), the dataset D it was trained on and this method's rollouts of epochs 1..i-1."""
    context = GateContext(world, setup.gate, method.schedule, epoch, method.robot, novice, dataset, tuple(history))
    return get_method(method.name).make_gate(context)


def collect_seed_data(
    world: WorldConfig, setup: ExpertSetup, labels: int, seed: int, *, max_steps: int = 200_000,
    progress: Progress | None = None,
) -> Records:
    """D_BC: `labels` expert labels from expert-only driving (epoch 0)."""
    env = WeaveSim(world=world)
    return collect(env, make_expert(world, setup), ExpertOnlyGate(), None, labels=labels, max_steps=max_steps,
                   seed=seed, epoch=0, progress=progress)


def rollout_epoch(
    world: WorldConfig, setup: ExpertSetup, method: MethodSetup, novice: Novice | None, epoch: int, *,
    labels: int, max_steps: int, seed: int, progress: Progress | None = None,
    starts: str = "nominal", start_set: EvalConfig | None = None,
    dataset: Records | None = None, history: Sequence[Records] = (),
) -> Records:
    """One epoch of data gathering with pi_i = gate ? expert : N_i. Returns every step taken
    (labelled rows are D_i, the doubts at takeover rows are I_i).

    starts "nominal": each road starts at a lane centre (the env's default); "random": a method
    whose novice drives (DAgger, HG-DAgger) starts road j, derive_seed(seed, epoch, j), from a
    random state in S that the expert recovers from (hgd.evaluation.starts.RandomStarts, S's
    settings from start_set); BC's expert-only epochs keep the nominal starts.

    dataset (D, what N_i was trained on) and history (this method's rollouts of epochs 1..i-1)
    are read by the robot-gated methods' gates only (hgd.algorithms.methods: needs)."""
    if epoch < 1:
        raise ConfigError(f"rollout epochs start at 1, got {epoch}")
    env = WeaveSim(world=world)
    gate = make_gate(world, method, epoch, setup, novice=novice, dataset=dataset, history=history)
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
    dataset: Records, config: EnsembleConfig, progress: Callable[[int, float], None] | None = None
) -> tuple[Ensemble, TrainingReport]:
    observations, labels = dataset.training_arrays()
    return Ensemble.fit(observations, labels, config, progress=progress)


def training_seed(seed: int, method: str | None, epoch: int) -> int:
    """The ensemble seed for N_{epoch+1} of a method (N_1, shared, has method None)."""
    return derive_seed(seed, 0 if method is None else get_method(method).stream, epoch) % (2**31)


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
) -> Epoch:
    """Epoch i of Algorithm 1: roll out pi_i = gate ? expert : N_i (or take `rollout`, a person's
    session's records), D <- D u D_i, N_{i+1} <- fit on D with the epoch's ensemble seed.
    history: this method's rollouts of epochs 1..i-1 (read by thriftydagger's risk model only);
    start_set: S's settings for protocol.starts = random (the evaluation config's)."""
    if rollout is None:
        rollout = rollout_epoch(world, setup, method, novice, epoch, labels=protocol.labels_per_epoch, starts=protocol.starts,
                                max_steps=protocol.max_steps_per_epoch, seed=seed, progress=progress,
                                dataset=dataset, history=history, start_set=start_set)
    dataset = aggregate([dataset, rollout])
    config = dataclasses.replace(ensemble, seed=training_seed(seed, method.name, epoch))
    trained, report = train_novice(dataset, config)
    return Epoch(rollout, dataset, trained, report)


def threshold_of(method: MethodSetup, rollouts: Sequence[Records]) -> ThresholdFit | None:
    """tau from the method's intervention log (Eq. 4): None for a method that does not fit one,
    or when its gate never fired (an empty log has no tau)."""
    if not get_method(method.name).fits_tau:
        return None
    log = Records.concatenate(list(rollouts)).interventions() if rollouts else None
    return fit_threshold(log) if log is not None and log.size else None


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
    over run_epoch; on_epoch(i, epoch) sees each epoch's result (to persist it); start_set: S's
    settings for protocol.starts = random."""
    timings = {"epoch_s": 0.0}
    novices, rollouts, counts = [first_novice], [], [seed_data.n_labels]
    dataset = seed_data
    for i in range(1, protocol.epochs + 1):
        t0 = time.perf_counter()
        result = run_epoch(world, setup, method, protocol, ensemble, novices[-1], dataset, i, seed,
                           history=tuple(rollouts), start_set=start_set)
        timings["epoch_s"] += time.perf_counter() - t0
        dataset = result.dataset
        rollouts.append(result.rollout)
        novices.append(result.novice)
        counts.append(dataset.n_labels)
        if on_epoch is not None:
            on_epoch(i, result)
    return MethodRun(method.name, novices, counts, rollouts, threshold_of(method, rollouts), timings)


def interventions_per_metre(records: Records) -> float:
    metres = float(records.distance.sum(dtype="float64"))
    return int(records.takeover.sum()) / metres if metres > 0 else math.nan
