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
from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf._utils import get_yaml_loader
from omegaconf.errors import OmegaConfBaseException

from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.methods import ALL_METHODS, REGISTRY
from hgd.algorithms.schedules import SCHEDULES, make_schedule
from hgd.errors import ConfigError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.starts import check_start_set
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig
from hgd.experts.scripted import ExpertConfig
from hgd.novice.ensemble import EnsembleConfig
from hgd.person.config import PERSON_KINDS, SessionConfig, input_type
from hgd.protocol import ExpertSetup, MethodSetup, ProtocolConfig
from hgd.validate import from_mapping, full_paths
from hgd.world.config import WorldConfig
from pipeline.yaml_bounds import check_yaml_size

ROOT = Path(__file__).resolve().parent.parent
CONF_DIR = ROOT / "conf"
PARAMS_FILE = ROOT / "params.yaml"
DVC_FILE = ROOT / "dvc.yaml"


def _fields(cls: type, **retype: type | None) -> list[tuple[str, Any, Any]]:
    """(name, type, field) of each field of a frozen hgd config dataclass, OmegaConf-friendly, with
    the dataclass's own default: a tuple becomes a list, a config dataclass its twin (schema_of), a
    field without a default a mandatory value (???); `retype` narrows a field OmegaConf cannot
    type (a union of config dataclasses) to one of them, or leaves it out (None)."""
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        kind = retype[f.name] if f.name in retype else hints[f.name]
        if kind is None:
            continue
        if dataclasses.is_dataclass(kind):
            specs.append((f.name, Any, _nested(kind)))
            continue
        default = f.default if f.default is not dataclasses.MISSING else MISSING
        if f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        if typing.get_origin(kind) is tuple:
            kind = list[typing.get_args(kind)[0]]  # type: ignore[valid-type]
            specs.append((f.name, kind, dataclasses.field(default_factory=lambda d=default: list(d))))
        else:
            specs.append((f.name, kind, dataclasses.field(default=default)))
    return specs


def _schema(name: str, specs: list[tuple[str, Any, Any]]) -> type:
    schema = dataclasses.make_dataclass(name, specs)
    schema.__module__ = __name__
    globals()[schema.__name__] = schema  # importable by name, so a config pickles (to a worker process)
    return schema


@cache
def schema_of(cls: type) -> type:
    """A mutable OmegaConf-friendly twin of a frozen hgd config dataclass (its fields: _fields)."""
    return _schema(f"{cls.__name__}Schema", _fields(cls))


def _nested(cls: type) -> Any:
    return dataclasses.field(default_factory=schema_of(cls))


def _expert_schema(kind: str) -> type:
    """The expert section of `kind`: ExpertSetup's fields (input: the person's device config; none
    for the simulated expert), a person's session (SessionConfig), and `preset`, a name that only
    conf/ sets and the tracking records: the conf/expert preset the simulated person comes from (a
    person's config keeps HumanConfig's defaults, which are the `human` preset's)."""
    device = input_type(kind) if kind in PERSON_KINDS else None
    specs = _fields(ExpertSetup, input=device)
    after_kind = 1 + [name for name, *_ in specs].index("kind")  # where conf/expert/*.yaml write it
    specs[after_kind:after_kind] = [("preset", str, dataclasses.field(default="human"))]
    if device is not None:
        specs.append(("session", Any, _nested(SessionConfig)))
    return _schema(f"{kind.title()}ExpertSchema", specs)


EXPERT_SCHEMAS = {kind: _expert_schema(kind) for kind in ("simulated", *PERSON_KINDS)}
# the method section names the method; its schedule and robot settings are sections of their own
MethodSchema = _schema("MethodSchema", _fields(MethodSetup, schedule=None, robot=None))
SCHEDULE_KEY = "methods.dagger.schedule"  # where the `schedule` group's files put DAgger's beta schedule
# schedule fields the protocol sets rather than the schedule section: LinearSchedule's epochs
_FROM_PROTOCOL = ("epochs",)
# the schedule keys each kind reads: its schedule dataclass's fields (hgd.algorithms.schedules)
SCHEDULE_FIELDS = {kind: tuple(f.name for f in dataclasses.fields(cls) if f.name not in _FROM_PROTOCOL)
                   for kind, cls in SCHEDULES.items()}


def _schedule_schema() -> type:
    """The schedule section: kind and the union of the schedules' fields, each with its dataclass
    default (a field two schedules share, as initial, takes the first's: they agree)."""
    specs = {"kind": ("kind", str, dataclasses.field(default=MISSING))}
    for cls in SCHEDULES.values():
        for spec in _fields(cls):
            if spec[0] not in _FROM_PROTOCOL:
                specs.setdefault(spec[0], spec)
    return _schema("ScheduleSchema", list(specs.values()))


ScheduleSchema = _schedule_schema()


@dataclasses.dataclass
class TrackingSchema:
    enabled: bool = True
    uri: str = "sqlite:///outputs/mlflow.db"  # a local SQLite store: MLflow >= 3.13 refuses the plain file store
    experiment: str = "hgd"


def _methods_schema() -> type:
    """methods.<m> for every registered method: its name and the settings its gate reads, each set
    once, where that method's stages read it: DAgger's beta schedule (methods.dagger.schedule, the
    `schedule` group's files), a robot-gated method's keys of RobotGateConfig (methods.<m>.robot)."""
    robot_fields = {spec[0]: spec for spec in _fields(RobotGateConfig)}
    sections = []
    for name, entry in REGISTRY.items():
        specs = [("name", str, dataclasses.field(default=name))]
        if entry.reads_schedule:
            specs.append(("schedule", Any, dataclasses.field(default_factory=ScheduleSchema)))
        if entry.robot_keys:
            robot = _schema(f"{name.title()}RobotSchema", [robot_fields[k] for k in entry.robot_keys])
            specs.append(("robot", Any, dataclasses.field(default_factory=robot)))
        sections.append((name, Any, dataclasses.field(default_factory=_schema(f"{name.title()}SectionSchema", specs))))
    return _schema("MethodsSchema", sections)


@dataclasses.dataclass
class RootSchema:
    seed: Any = None  # the one training seed a stage is running for: set by the pipeline, not a setting
    env: Any = _nested(WorldConfig)
    expert: Any = dataclasses.field(default_factory=EXPERT_SCHEMAS["simulated"])  # validate puts a person's
    novice: Any = _nested(EnsembleConfig)
    method: Any = dataclasses.field(default_factory=MethodSchema)  # the method a stage, job or sweep runs
    methods: Any = dataclasses.field(default_factory=_methods_schema())  # every method's own settings
    protocol: Any = _nested(ProtocolConfig)
    eval: Any = _nested(EvalConfig)
    tracking: TrackingSchema = dataclasses.field(default_factory=TrackingSchema)


@cache
def store_schemas() -> None:
    """Hydra composes conf/ onto these schemas (conf/config.yaml's defaults list names them,
    conf/expert/*.yaml their kind's), so conf/ states only what differs from hgd's defaults and
    every key exists for an override (`env.lane_width=3.5`, in a sweep too). Called by compose and
    by the sweep's entry point, not on import: a DVC stage reads params.yaml and never loads Hydra."""
    from hydra.core.config_store import ConfigStore

    nodes = {f.name: f.default_factory for f in dataclasses.fields(RootSchema) if f.name not in ("seed", "expert")}
    for name, node in {**nodes, **{f"expert_{kind}": schema for kind, schema in EXPERT_SCHEMAS.items()}}.items():
        ConfigStore.instance().store(group="schema", name=name, node=node)


def validate(cfg: DictConfig | dict) -> DictConfig:
    """Merge onto the typed schema (naming any unknown key or bad type), then build the hgd
    dataclasses once so their range checks run before any work."""
    try:
        plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    except OmegaConfBaseException as exc:  # e.g. an interpolation naming no key
        raise ConfigError(f"config key {getattr(exc, 'full_key', None)!r}: {str(exc).splitlines()[0]}") from None
    plain = {k: v for k, v in plain.items() if k != "hydra"}
    expert = plain.get("expert")
    kind = expert.get("kind") if isinstance(expert, dict) else None
    try:
        root = OmegaConf.structured(RootSchema)
        if kind in PERSON_KINDS:
            root.expert = OmegaConf.structured(EXPERT_SCHEMAS[kind])
        merged = OmegaConf.merge(root, plain)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        raise ConfigError(f"config key {key!r}: {str(exc).splitlines()[0]}") from None
    unset = sorted(OmegaConf.missing_keys(merged))
    if unset:
        raise ConfigError(f"config key(s) {', '.join(unset)} must be set (conf/ sets them; hgd has no default)")
    world(merged), expert_setup(merged), session(merged), ensemble(merged), protocol(merged), evaluation(merged)
    check_start_set(world(merged), evaluation(merged))
    for name in ALL_METHODS:
        method_setup(merged, name)
    method_setup(merged)
    return merged


def _preset_choice(overrides: list[str]) -> list[str]:
    """`expert.preset=X` picks the preset's group file, as `expert=X` does: presets live in conf/expert/."""
    out = []
    for o in overrides:
        key, _, value = o.partition("=")
        if key.lstrip("+") == "expert.preset":
            _check_preset(value)
            o = f"expert={value}"
        out.append(o)
    return out


def _check_preset(name: str) -> None:
    if name not in _expert_presets():
        raise ConfigError(f"unknown expert preset {name!r} (known: {', '.join(_expert_presets())}; conf/expert/)")


def preset_human(name: str) -> HumanConfig:
    """The simulated person of the conf/expert preset `name` (e.g. ideal), composed from conf/."""
    _check_preset(name)
    return expert_setup(compose([f"expert={name}"])).human


@cache
def _expert_presets() -> tuple[str, ...]:
    """The simulated persons of conf/expert/: its files that name no person's device (kind)."""
    def kind(path: Path) -> str:
        return (yaml.safe_load(path.read_text()) or {}).get("kind", "simulated")

    return tuple(sorted(p.stem for p in (CONF_DIR / "expert").glob("*.yaml") if kind(p) not in PERSON_KINDS))


def compose(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """The validated config of conf/config.yaml with Hydra overrides (group choices and keys)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException as OmegaConfError

    store_schemas()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = hydra_compose(config_name="config", overrides=_preset_choice(list(overrides)))
    except (HydraException, OmegaConfError) as exc:
        raise ConfigError(hydra_message(exc)) from None
    return validate(cfg)


def hydra_message(exc: BaseException) -> str:
    """Hydra's message on one line: the override at fault and, where it lists them, the available
    options ("... Available options in 'schedule': constant, exponential, linear"), or the key the
    schema refuses its value for; its config search path is left out."""
    text = str(exc).split("\nConfig search path:")[0]
    head, _, rest = text.partition("\n\n")
    message = " ".join(head.split())
    lines = [line.strip() for line in rest.splitlines() if line.strip()]
    if lines:
        message += f". {lines[0]} {', '.join(lines[1:])}".rstrip()
    cause = exc.__cause__  # an override the schema refuses (a wrong type): the key at fault and why
    if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
        message += f": config key {cause.full_key!r}: {str(cause).splitlines()[0]}"
    return message


@cache
def _yaml_loader() -> type:
    """OmegaConf.load's YAML rules (its float resolver, no timestamps, a duplicate key refused) on
    libyaml's parser, which reads params.yaml about 30 times faster than the pure-Python one; a
    document beyond the size bounds (check_yaml_size) is refused before it is built."""
    rules = get_yaml_loader()
    if not hasattr(yaml, "CSafeLoader"):  # PyYAML built without libyaml
        class Bounded(rules):
            def __init__(self, stream) -> None:
                check_yaml_size(stream)
                super().__init__(stream)

        return Bounded

    class Loader(yaml.CSafeLoader):
        yaml_implicit_resolvers = rules.yaml_implicit_resolvers
        yaml_constructors = rules.yaml_constructors

        def __init__(self, stream) -> None:
            check_yaml_size(stream)
            super().__init__(stream)

        def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
            seen: set[str] = set()
            for key, _ in node.value:
                if key.tag == yaml.resolver.BaseResolver.DEFAULT_SCALAR_TAG:
                    if key.value in seen:
                        raise yaml.constructor.ConstructorError("while constructing a mapping", node.start_mark,
                                                                f"found duplicate key {key.value}", key.start_mark)
                    seen.add(key.value)
            return super().construct_mapping(node, deep=deep)

    return Loader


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
        data = yaml.load(path.read_bytes(), Loader=_yaml_loader())
        cfg = OmegaConf.create({} if data is None else data)  # an empty file, as OmegaConf.load reads it
    except (OSError, UnicodeDecodeError, yaml.YAMLError, OmegaConfBaseException) as exc:
        raise ConfigError(f"{path} is not readable YAML ({' '.join(str(exc).split())}): {regenerate}") from None
    if not isinstance(cfg, DictConfig):
        raise ConfigError(f"{path} holds a {type(cfg).__name__}, not a mapping of settings: {regenerate}")
    if not isinstance(cfg.get("methods"), DictConfig):
        raise ConfigError(f"{path} lacks methods: {regenerate}")
    schedule = OmegaConf.select(cfg, SCHEDULE_KEY, default=None)
    if not isinstance(schedule, DictConfig):
        raise ConfigError(f"{path} lacks {SCHEDULE_KEY} (a mapping): {regenerate}")
    if overrides:
        try:
            cfg = OmegaConf.merge(cfg, dotlist)
        except OmegaConfBaseException as exc:
            raise ConfigError(f"overrides {' '.join(overrides)}: {str(exc).splitlines()[0]}") from None
    return validate(cfg)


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
        kind=e["kind"],
        human=from_mapping(HumanConfig, e["human"], "expert.human"),
        driver=from_mapping(ExpertConfig, e["driver"], "expert.driver"),
        gate=from_mapping(GateConfig, e["gate"], "expert.gate"),
        input=from_mapping(input_type(e["kind"]), e["input"], "expert.input") if e["kind"] in PERSON_KINDS else None,
    )


def session(cfg: DictConfig) -> SessionConfig:
    """A person's session settings (defaults for the simulated expert, which has none)."""
    return from_mapping(SessionConfig, _section(cfg, "expert").get("session"), "expert.session")


def schedule(cfg: DictConfig):
    """DAgger's beta schedule, from methods.dagger.schedule (the `schedule` group's files)."""
    s = OmegaConf.to_container(OmegaConf.select(cfg, SCHEDULE_KEY), resolve=True)
    kind = s.pop("kind")
    params = SCHEDULE_FIELDS.get(kind, ())
    reads = {f.name for f in dataclasses.fields(SCHEDULES[kind])} if kind in SCHEDULES else set()
    extra = {k: cfg.protocol[k] for k in _FROM_PROTOCOL if k in reads}
    try:
        return make_schedule(kind, **{k: s[k] for k in params}, **extra)
    except ConfigError as exc:  # hgd names a schedule's keys schedule.<key>; the config holds them here
        raise ConfigError(full_paths(str(exc), SCHEDULE_KEY, {"kind", *reads})) from None


def method_setup(cfg: DictConfig, name: str | None = None) -> MethodSetup:
    """The method `name` (default: the config's method) with its own settings from methods.<name>."""
    name = name or cfg.method.name
    section = OmegaConf.select(cfg, f"methods.{name}.robot", default=None)
    robot = {} if section is None else OmegaConf.to_container(section, resolve=True)
    return MethodSetup(name, schedule(cfg), robot=from_mapping(RobotGateConfig, robot, f"methods.{name}.robot"))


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
