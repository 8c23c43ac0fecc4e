"""How every stage gets its configuration.

conf/ (Hydra) is the one source of every parameter. Two ways in:
- `compose(overrides)`: Hydra's compose API on conf/, for sweeps, tests and params.yaml;
- `load_params()`: params.yaml, the composition DVC tracks (written by `python -m
  pipeline.params`, or by `dvc exp run` with Hydra composition enabled).
Both are checked against the typed schema below, built from hgd's own config
dataclasses, so a misspelt key or a wrong type stops the run at start, naming the key.
"""

from __future__ import annotations

import dataclasses
import typing
from functools import cache
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from hgd.algorithms.gates import RobotGateConfig
from hgd.algorithms.schedules import make_schedule
from hgd.errors import ConfigError
from hgd.evaluation.config import EvalConfig
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig
from hgd.experts.scripted import ExpertConfig
from hgd.novice.ensemble import EnsembleConfig
from hgd.person.config import JoystickConfig, KeyboardConfig, SessionConfig
from hgd.protocol import ExpertSetup, MethodSetup, ProtocolConfig
from hgd.world.config import WorldConfig, from_mapping
from pipeline.plan import chain

ROOT = Path(__file__).resolve().parent.parent
CONF_DIR = ROOT / "conf"
PARAMS_FILE = ROOT / "params.yaml"


@cache
def schema_of(cls: type) -> type:
    """A mutable OmegaConf-friendly twin of a frozen hgd config dataclass (tuples become lists)."""
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        if typing.get_origin(kind) is tuple:
            kind = list[typing.get_args(kind)[0]]  # type: ignore[valid-type]
            specs.append((f.name, kind, dataclasses.field(default_factory=lambda d=default: list(d))))
        else:
            specs.append((f.name, kind, dataclasses.field(default=default)))
    schema = dataclasses.make_dataclass(f"{cls.__name__}Schema", specs)
    schema.__module__ = __name__
    globals()[schema.__name__] = schema  # importable by name, so a config pickles (to a worker process)
    return schema


def _nested(cls: type) -> Any:
    return dataclasses.field(default_factory=schema_of(cls))


@dataclasses.dataclass
class ExpertSchema:
    kind: str = "simulated"  # simulated | keyboard | joystick
    preset: str = "human"
    human: Any = _nested(HumanConfig)
    driver: Any = _nested(ExpertConfig)
    gate: Any = _nested(GateConfig)


@dataclasses.dataclass
class KeyboardExpertSchema(ExpertSchema):
    kind: str = "keyboard"
    input: Any = _nested(KeyboardConfig)
    session: Any = _nested(SessionConfig)


@dataclasses.dataclass
class JoystickExpertSchema(ExpertSchema):
    kind: str = "joystick"
    input: Any = _nested(JoystickConfig)
    session: Any = _nested(SessionConfig)


# a person's expert config has their device's mapping (input) and their session's settings
PERSON_SCHEMAS = {"keyboard": (KeyboardExpertSchema, KeyboardConfig), "joystick": (JoystickExpertSchema, JoystickConfig)}


@dataclasses.dataclass
class MethodSchema:
    name: str = "hgdagger"


@dataclasses.dataclass
class ScheduleSchema:
    kind: str = "exponential"
    initial: float = 0.85
    decay: float = 0.85  # exponential
    final: float = 0.15  # linear
    beta: float = 0.5  # constant


@dataclasses.dataclass
class TrackingSchema:
    enabled: bool = True
    uri: str = "sqlite:///outputs/mlflow.db"
    experiment: str = "hgd"


@dataclasses.dataclass
class RootSchema:
    seed: Any = None  # the one training seed a stage is running for: set by the pipeline, not a setting
    env: Any = _nested(WorldConfig)
    expert: ExpertSchema = dataclasses.field(default_factory=ExpertSchema)
    novice: Any = _nested(EnsembleConfig)
    method: MethodSchema = dataclasses.field(default_factory=MethodSchema)
    schedule: ScheduleSchema = dataclasses.field(default_factory=ScheduleSchema)
    protocol: Any = _nested(ProtocolConfig)
    eval: Any = _nested(EvalConfig)
    tracking: TrackingSchema = dataclasses.field(default_factory=TrackingSchema)
    robot: Any = _nested(RobotGateConfig)  # the robot-gated methods' settings (ensembledagger, thriftydagger)


# keys params.yaml carries beyond the schema: what dvc.yaml's matrix and per-method params read
DERIVED_KEYS = ("methods", "chain")


def validate(cfg: DictConfig | dict) -> DictConfig:
    """Merge onto the typed schema (naming any unknown key or bad type), then build the hgd
    dataclasses once so their range checks run before any work."""
    try:
        plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    except OmegaConfBaseException as exc:  # e.g. an interpolation naming no key
        raise ConfigError(f"config key {getattr(exc, 'full_key', None)!r}: {str(exc).splitlines()[0]}") from None
    plain = {k: v for k, v in plain.items() if k not in DERIVED_KEYS and k != "hydra"}
    expert = plain.get("expert")
    person = PERSON_SCHEMAS.get(expert.get("kind")) if isinstance(expert, dict) else None
    try:
        root = OmegaConf.structured(RootSchema)
        if person is not None:
            root.expert = OmegaConf.structured(person[0])
        merged = OmegaConf.merge(root, plain)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        raise ConfigError(f"config key {key!r}: {str(exc).splitlines()[0]}") from None
    world(merged), expert_setup(merged), session(merged), ensemble(merged), protocol(merged), evaluation(merged)
    starts_in_world(world(merged), evaluation(merged))
    for name in ("bc", "dagger", "hgdagger"):
        method_setup(merged, name)
    method_setup(merged)
    return merged


def starts_in_world(w: WorldConfig, ev: EvalConfig) -> None:
    """The set S the evaluation draws its starts from (hgd.evaluation.safety) must hold states a
    reset accepts: on the road, at most max_speed, heading within [-pi, pi]."""
    if ev.safety_y_range > w.half_width:
        raise ConfigError(f"eval.safety_y_range {ev.safety_y_range} reaches off the road (its edges are at "
                          f"|y| = {w.half_width:g} m for env.lane_width {w.lane_width})")
    if ev.safety_speed_max > w.max_speed:
        raise ConfigError(f"eval.safety_speed_max {ev.safety_speed_max} exceeds env.max_speed {w.max_speed}")
    if ev.safety_heading_deg > 180:
        raise ConfigError(f"eval.safety_heading_deg must be at most 180, got {ev.safety_heading_deg}")


def _preset_choice(overrides: list[str]) -> list[str]:
    """`expert.preset=X` picks the preset's group file, as `expert=X` does: presets live in conf/expert/."""
    out = []
    for o in overrides:
        key, _, value = o.partition("=")
        out.append(f"expert={value}" if key.lstrip("+") == "expert.preset" and value in _expert_presets() else o)
    return out


@cache
def _expert_presets() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in (CONF_DIR / "expert").glob("*.yaml") if "preset:" in p.read_text()))


def compose(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """The validated config of conf/config.yaml with Hydra overrides (group choices and keys)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException as OmegaConfError

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = hydra_compose(config_name="config", overrides=_preset_choice(list(overrides)))
    except (HydraException, OmegaConfError) as exc:
        raise ConfigError(hydra_message(exc)) from None
    return validate(cfg)


def hydra_message(exc: BaseException) -> str:
    """Hydra's message on one line: the override at fault and, where it lists them, the available
    options ("... Available options in 'schedule': constant, exponential, linear"); its config
    search path is left out."""
    text = str(exc).split("\nConfig search path:")[0]
    head, _, rest = text.partition("\n\n")
    message = " ".join(head.split())
    lines = [line.strip() for line in rest.splitlines() if line.strip()]
    if lines:
        message += f". {lines[0]} {', '.join(lines[1:])}".rstrip()
    return message


def load_params(path: Path = PARAMS_FILE, overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """params.yaml (as DVC sees it) with optional `key=value` overrides, validated."""
    bad = [o for o in overrides if "=" not in o]
    if bad:
        raise ConfigError(f"overrides must look like key=value, got {', '.join(bad)}")
    try:
        dotlist = OmegaConf.from_dotlist(list(overrides))
    except (OmegaConfBaseException, yaml.YAMLError) as exc:
        raise ConfigError(f"overrides {' '.join(overrides)}: {' '.join(str(exc).split())}") from None
    _refuse_group_choices(overrides, dotlist)
    if not path.exists():
        raise ConfigError(f"{path} not found: run `python -m pipeline.params` to compose it from conf/")
    regenerate = "regenerate it with `python -m pipeline.params [overrides]`"
    try:
        cfg = OmegaConf.load(path)
    except (OSError, UnicodeDecodeError, yaml.YAMLError, OmegaConfBaseException) as exc:
        raise ConfigError(f"{path} is not readable YAML ({' '.join(str(exc).split())}): {regenerate}") from None
    if not isinstance(cfg, DictConfig):
        raise ConfigError(f"{path} holds a {type(cfg).__name__}, not a mapping of settings: {regenerate}")
    if not isinstance(cfg.get("methods"), DictConfig) or not isinstance(cfg.get("chain"), DictConfig):
        raise ConfigError(f"{path} lacks methods/chain: {regenerate}")
    schedule = OmegaConf.select(cfg, "methods.dagger.schedule", default=None)
    if not isinstance(schedule, DictConfig):
        raise ConfigError(f"{path} lacks methods.dagger.schedule (a mapping): {regenerate}")
    cfg.schedule = schedule  # the schedule's one place in params.yaml
    if overrides:
        try:
            cfg = OmegaConf.merge(cfg, dotlist)
        except OmegaConfBaseException as exc:
            raise ConfigError(f"overrides {' '.join(overrides)}: {str(exc).splitlines()[0]}") from None
    checked = validate(cfg)
    if OmegaConf.to_container(cfg.chain) != chain(checked.protocol.epochs):
        raise ConfigError(f"{path} is stale: its chain does not match protocol.epochs={checked.protocol.epochs}; "
                          f"{regenerate}")
    return checked


@cache
def config_groups() -> tuple[str, ...]:
    """The config groups of conf/ (its folders: env, eval, expert, ...; hydra's own aside)."""
    # hydra/ holds launchers, study/ the condition study's specs (pipeline.study): not groups of the root config
    return tuple(sorted(p.name for p in CONF_DIR.iterdir() if p.is_dir() and p.name not in ("hydra", "study")))


def _refuse_group_choices(overrides: list[str] | tuple[str, ...], dotlist: DictConfig) -> None:
    """`schedule=linear` picks a file of conf/schedule/: params.yaml holds the composition, not the
    choice, so a stage cannot make it (a mapping, `env={lane_width: 3.5}`, merges as keys do)."""
    for o in overrides:
        key, _, value = o.partition("=")
        group = key.strip().lstrip("+~")
        if group in config_groups() and not isinstance(dotlist.get(key.strip()), DictConfig):
            raise ConfigError(f"{o} is a group choice: compose it into params.yaml with "
                              f"`python -m pipeline.params {group}={value}`")


# -- cfg -> hgd dataclasses ----------------------------------------------------------
def _section(cfg: DictConfig, key: str) -> dict:
    return OmegaConf.to_container(cfg[key], resolve=True)  # type: ignore[return-value]


def world(cfg: DictConfig) -> WorldConfig:
    return from_mapping(WorldConfig, _section(cfg, "env"), "env")


def expert_setup(cfg: DictConfig) -> ExpertSetup:
    e = _section(cfg, "expert")
    return ExpertSetup(
        preset=e["preset"],
        human=from_mapping(HumanConfig, e["human"], "expert.human"),
        driver=from_mapping(ExpertConfig, e["driver"], "expert.driver"),
        gate=from_mapping(GateConfig, e["gate"], "expert.gate"),
        kind=e["kind"],
        input=from_mapping(PERSON_SCHEMAS[e["kind"]][1], e["input"], "expert.input") if e["kind"] in PERSON_SCHEMAS else None,
    )


def session(cfg: DictConfig) -> SessionConfig:
    """A person's session settings (defaults for the simulated expert, which has none)."""
    return from_mapping(SessionConfig, _section(cfg, "expert").get("session"), "expert.session")


# the schedule keys each kind reads (ScheduleSchema holds the union)
SCHEDULE_FIELDS = {"exponential": ("initial", "decay"), "linear": ("initial", "final"), "constant": ("beta",)}


def schedule(cfg: DictConfig):
    s = _section(cfg, "schedule")
    kind = s.pop("kind")
    params = SCHEDULE_FIELDS.get(kind, ())
    extra = {"epochs": cfg.protocol.epochs} if kind == "linear" else {}
    return make_schedule(kind, **{k: s[k] for k in params}, **extra)


def method_setup(cfg: DictConfig, name: str | None = None) -> MethodSetup:
    return MethodSetup(name or cfg.method.name, schedule(cfg), robot=from_mapping(RobotGateConfig, _section(cfg, "robot"), "robot"))


def ensemble(cfg: DictConfig) -> EnsembleConfig:
    return from_mapping(EnsembleConfig, _section(cfg, "novice"), "novice")


def protocol(cfg: DictConfig) -> ProtocolConfig:
    return from_mapping(ProtocolConfig, _section(cfg, "protocol"), "protocol")


def evaluation(cfg: DictConfig) -> EvalConfig:
    return from_mapping(EvalConfig, _section(cfg, "eval"), "eval")


def flatten(cfg: DictConfig) -> dict[str, Any]:
    """Dotted key -> value, for MLflow params and summaries."""
    out: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}.{k}" if prefix else str(k))
        else:
            out[prefix] = node

    walk(OmegaConf.to_container(cfg, resolve=True), "")
    return out
