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
from hgd.algorithms.methods import ALL_METHODS, GateContext
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice, collect, derive_seed
from hgd.algorithms.schedules import MAX_EPOCHS, BetaSchedule, ExponentialSchedule
from hgd.algorithms.threshold import ThresholdFit, fit_threshold
from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.starts import RandomStarts
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig, SimulatedHuman
from hgd.experts.scripted import ExpertConfig, ScriptedExpert
from hgd.novice.ensemble import Ensemble, EnsembleConfig, TrainingReport
from hgd.person.config import PERSON_KINDS, JoystickConfig, KeyboardConfig, default_input, input_type
from hgd.validate import SEED_MAX, Range, check_number, check_ranges, number
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim

Progress = Callable[[int, int], None]

MAX_STEPS = 10_000_000  # steps (or labels) of one collection: a step is a 114-byte row of Records, 10 million ~1.1 GB
MAX_SEEDS = 1_000  # training seeds of one protocol: each reruns every method's epochs


@dataclass(frozen=True)
class ExpertSetup:
    """Who labels: pi_H, the simulated person around it (`human`: by default the paper-faithful
    person), their gate; or (kind keyboard | joystick) a real person at that device, mapped by `input`."""

    kind: str = "simulated"  # simulated | keyboard | joystick
    human: HumanConfig = field(default_factory=HumanConfig)
    driver: ExpertConfig = field(default_factory=ExpertConfig)
    gate: GateConfig = field(default_factory=GateConfig)
    input: KeyboardConfig | JoystickConfig | None = None  # a person's device mapping (default: the kind's)

    def __post_init__(self) -> None:
        if self.kind not in ("simulated", *PERSON_KINDS):
            raise ConfigError(f"unknown expert.kind {self.kind!r} (known: simulated, {', '.join(PERSON_KINDS)})")
        if self.kind in PERSON_KINDS:
            if self.input is None:
                object.__setattr__(self, "input", default_input(self.kind))
            elif type(self.input) is not input_type(self.kind):
                raise ConfigError(f"expert.kind {self.kind!r} needs a {input_type(self.kind).__name__} "
                                  f"as expert.input, got {type(self.input).__name__}")

    @property
    def is_person(self) -> bool:
        """A real person at a device (keyboard, joystick) labels, not the simulated expert."""
        return self.kind in PERSON_KINDS


@dataclass(frozen=True)
class MethodSetup:
    name: str
    schedule: BetaSchedule = field(default_factory=ExponentialSchedule)  # used by dagger only
    robot: RobotGateConfig = field(default_factory=RobotGateConfig)  # used by ensembledagger, thriftydagger only

    def __post_init__(self) -> None:
        get_method(self.name)  # refuses an unknown name, listing the known ones


@dataclass(frozen=True)
class ProtocolConfig:
    # Every number has a range (hgd.validate), bounded where it drives time or memory: a step is
    # simulated and recorded (a row of Records), an epoch retrains the ensemble, a seed reruns it all.
    seed_labels: int = number(10_000, 1, MAX_STEPS)  # |D_BC|, [1, 10 million]
    epochs: int = number(5, 1, MAX_EPOCHS)  # K, [1, 100]: one rollout, aggregate and training stage per method each
    labels_per_epoch: int = number(2_000, 0, MAX_STEPS)  # [0, 10 million]
    # [1, 10 million]: bounds HG-DAgger epochs whose novice rarely needs help (the paper's footnote: an epoch
    # may end before its labels)
    max_steps_per_epoch: int = number(40_000, 1, MAX_STEPS)
    max_seed_steps: int = number(200_000, 1, MAX_STEPS)  # [1, 10 million]
    # training seeds: the whole protocol runs once for each; 1 to MAX_SEEDS = 1,000 of them, each in [0, 2**31 - 1]
    seeds: tuple[int, ...] = (1, 2, 3, 4, 5)
    starts: str = "nominal"  # training rollouts of DAgger and HG-DAgger: nominal (lane centre) | random (in S)
    # the methods a pipeline run compares (its DAG): the paper's three and the robot-gated two beyond it
    methods: tuple[str, ...] = ALL_METHODS

    def __post_init__(self) -> None:
        check_ranges(self, "protocol")
        seeds = list(self.seeds)
        if not 1 <= len(seeds) <= MAX_SEEDS:
            raise ConfigError(f"protocol.seeds must list 1 to {MAX_SEEDS} training seed values, got {len(seeds)}")
        for i, s in enumerate(seeds):
            check_number(f"protocol.seeds[{i}]", s, Range(0, SEED_MAX), integer=True)
        twice = sorted({s for s in seeds if seeds.count(s) > 1})
        if twice:
            raise ConfigError(f"protocol.seeds lists {', '.join(map(str, twice))} more than once: {seeds}")
        object.__setattr__(self, "seeds", tuple(int(s) for s in seeds))
        if self.starts not in ("nominal", "random"):
            raise ConfigError(f"protocol.starts must be nominal or random, got {self.starts!r}")
        methods = list(self.methods) if isinstance(self.methods, (list, tuple)) else None
        if not methods:
            raise ConfigError(f"protocol.methods must list at least one method, got {self.methods!r}")
        for name in methods:
            try:
                get_method(name)
            except ConfigError as exc:
                raise ConfigError(f"protocol.methods: {exc}") from None
        twice = sorted({m for m in methods if methods.count(m) > 1})
        if twice:
            raise ConfigError(f"protocol.methods lists {', '.join(twice)} more than once: {methods}")
        object.__setattr__(self, "methods", tuple(methods))


def make_expert(world: WorldConfig, setup: ExpertSetup) -> SimulatedHuman:
    if setup.is_person:
        raise ConfigError(f"expert kind {setup.kind!r} is a real person: their labels come from a real-time "
                          "session with their input device, not from a simulated expert")
    return SimulatedHuman(ScriptedExpert(world, setup.driver), setup.human, world.dt)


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
    dataset: Records | None = None, history: Sequence[Records] = (), gate: Gate | None = None,
) -> Records:
    """One epoch of data gathering with pi_i = gate ? expert : N_i. Returns every step taken
    (labelled rows are D_i, the doubts at takeover rows are I_i).

    starts "nominal": each road starts at a lane centre (the env's default); "random": a method
    whose novice drives (DAgger, HG-DAgger) starts road j, derive_seed(seed, epoch, j), from a
    random state in S that the expert recovers from (hgd.evaluation.starts.RandomStarts, S's
    settings from start_set); BC's expert-only epochs keep the nominal starts.

    dataset (D, what N_i was trained on) and history (this method's rollouts of epochs 1..i-1)
    are read by the robot-gated methods' gates only (hgd.algorithms.methods: needs); `gate`, the
    epoch's gate already built by make_gate (a caller that reads it too), replaces building it here."""
    if epoch < 1:
        raise ConfigError(f"rollout epochs start at 1, got {epoch}")
    env = WeaveSim(world=world)
    if gate is None:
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
