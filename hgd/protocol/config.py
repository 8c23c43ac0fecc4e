"""The protocol's settings: who labels (ExpertSetup), which method (MethodSetup), the
protocol's sizes and seeds (ProtocolConfig), and what one training seed's run reads (RunConfig)."""


from __future__ import annotations

from dataclasses import dataclass, field

from hgd.algorithms.methods import ALL_METHODS
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.schedules import MAX_EPOCHS, BetaSchedule, ExponentialSchedule
from hgd.errors import ConfigError
from hgd.evaluation.config import EvalConfig
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig
from hgd.experts.scripted import ExpertConfig
from hgd.novice.config import EnsembleConfig
from hgd.person.config import (
    PERSON_KINDS,
    JoystickConfig,
    KeyboardConfig,
    default_input,
    input_type,
)
from hgd.validate import SEED_MAX, Range, check_number, check_ranges, number
from hgd.world.config import WorldConfig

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
    seeds: tuple[int, ...] = tuple(range(1, 11))  # ten: enough for the verdicts to decide (issue 21; 5 before)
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


@dataclass(frozen=True)
class RunConfig:
    """What every step of one training seed's run reads: the world, who labels, the protocol's sizes,
    the novice's fit, S's settings (for protocol.starts = random: the evaluation config's) and the seed."""

    world: WorldConfig
    expert: ExpertSetup
    protocol: ProtocolConfig
    seed: int
    novice: EnsembleConfig = field(default_factory=EnsembleConfig)
    start_set: EvalConfig = field(default_factory=EvalConfig)
