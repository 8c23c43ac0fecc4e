"""How every stage gets its configuration.

conf/ (Hydra) is the one source of every parameter. Two ways in:
- `compose(overrides)`: Hydra's compose API on conf/, for sweeps, tests and params.yaml;
- `load_params()`: params.yaml, the composition DVC tracks (written by `python -m
  pipeline.params`, or by `dvc exp run` with Hydra composition enabled).
Both are checked against the typed schema (pipeline.base.schema), built from hgd's own config
dataclasses, so a misspelt key or a wrong type stops the run at start, naming the key.
"""

from __future__ import annotations

import dataclasses
from functools import cache
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from omegaconf.nodes import BooleanNode

from hgd.algorithms.methods import ALL_METHODS
from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.schedules import SCHEDULES, make_schedule
from hgd.errors import ConfigError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.starts import check_start_set
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig
from hgd.experts.scripted import ExpertConfig
from hgd.novice.ensemble import EnsembleConfig
from hgd.person.config import PERSON_KINDS, SessionConfig, input_type
from hgd.protocol import ExpertSetup, MethodSetup, ProtocolConfig, RunConfig
from hgd.validate import from_mapping, full_paths
from hgd.world.config import WorldConfig
from pipeline.base.schema import _FROM_PROTOCOL, EXPERT_SCHEMAS, SCHEDULE_FIELDS, SCHEDULE_KEY, RootSchema, store_schemas
from pipeline.base.yaml_bounds import yaml_loader

ROOT = Path(__file__).resolve().parents[2]
CONF_DIR = ROOT / "conf"
PARAMS_FILE = ROOT / "params.yaml"
DVC_FILE = ROOT / "dvc.yaml"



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
    root = OmegaConf.structured(RootSchema)
    if kind in PERSON_KINDS:  # a person's expert section has its own schema (its session, its input)
        root.expert = OmegaConf.structured(EXPERT_SCHEMAS[kind])
    try:
        merged = OmegaConf.merge(root, plain)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None) or None
        section = None if key else _section_given_a_value(root, plain)
        if section is not None:  # OmegaConf names no key when a whole section is given one value
            path, value, example = section
            raise ConfigError(f"{path} is a section of settings (e.g. {example}=...), not a value: "
                              f"got {path}={value!r}") from None
        raise ConfigError(f"config key {key!r}: {str(exc).splitlines()[0]}" if key else
                          f"config: {str(exc).splitlines()[0]}") from None
    unset = sorted(OmegaConf.missing_keys(merged))
    if unset:
        raise ConfigError(f"config key(s) {', '.join(unset)} must be set (conf/ sets them; hgd has no default)")
    _check_bools(merged, plain)
    _check_tracking(merged.tracking)
    world(merged), expert_setup(merged), session(merged), ensemble(merged), protocol(merged), evaluation(merged)
    _check_across(merged)
    check_start_set(world(merged), evaluation(merged))
    for name in ALL_METHODS:
        method_setup(merged, name)
    method_setup(merged)
    return merged


def _section_given_a_value(schema: DictConfig, plain: dict, prefix: str = "") -> tuple[str, Any, str] | None:
    """(dotted key, value, the dotted key of one of its settings) of the first section of `schema` that
    `plain` sets to a plain value."""
    for key, given in plain.items():
        node = schema._get_node(key) if isinstance(schema, DictConfig) and key in schema else None
        if isinstance(node, DictConfig):
            if not isinstance(given, dict):
                return f"{prefix}{key}", given, _a_setting(node, f"{prefix}{key}")
            found = _section_given_a_value(node, given, f"{prefix}{key}.")
            if found:
                return found
    return None


def _a_setting(section: DictConfig, path: str) -> str:
    """The dotted key of a section's first setting that is a value, not a section (methods -> methods.bc.name)."""
    for key in section.keys():
        node = section._get_node(key)
        return _a_setting(node, f"{path}.{key}") if isinstance(node, DictConfig) else f"{path}.{key}"
    return f"{path}.<key>"


def _check_bools(merged: DictConfig, plain: dict, prefix: str = "") -> None:
    """A true/false setting of `plain` (a file's or the overrides' own values) takes true or false:
    OmegaConf would read 1, 2 or "yes" as true when merging them onto the schema."""
    for key, given in plain.items():
        node = merged._get_node(key) if key in merged else None
        if isinstance(node, DictConfig) and isinstance(given, dict):
            _check_bools(node, given, f"{prefix}{key}.")
        elif isinstance(node, BooleanNode) and not isinstance(given, bool):
            raise ConfigError(f"config key '{prefix}{key}' is true or false, got {given!r}")


TRACKING_SCHEMES = ("sqlite:///", "http://", "https://", "databricks", "postgresql", "mysql", "mssql")  # MLflow >= 3.13 refuses file:


def _check_tracking(tracking: DictConfig) -> None:
    """tracking.uri names an MLflow store and tracking.experiment an experiment, before any work."""
    if not str(tracking.experiment).strip():
        raise ConfigError("config key 'tracking.experiment' must name an MLflow experiment, got ''")
    if not str(tracking.uri).startswith(TRACKING_SCHEMES):
        raise ConfigError(f"config key 'tracking.uri' must be an MLflow tracking URI (sqlite:///PATH, http(s)://HOST:PORT, "
                          f"databricks, or a database URI), got {tracking.uri!r}")


def _check_across(cfg: DictConfig) -> None:
    """Limits one section sets for another: the expert cannot steer past the car's wheel."""
    car, driver = cfg.env.max_steering, cfg.expert.driver.max_steering
    if driver > car:
        raise ConfigError(f"config key 'expert.driver.max_steering' is {driver} rad, beyond the car's steering limit "
                          f"env.max_steering = {car} rad")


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
    except ValueError as exc:  # Hydra's parser, e.g. an integer of more digits than Python converts
        raise ConfigError(unparsable(overrides, exc)) from None
    check_overrides(cfg, overrides)
    return validate(cfg)


def check_overrides(cfg: DictConfig, overrides: list[str] | tuple[str, ...]) -> None:
    """What validate cannot see once Hydra has merged `overrides` onto the schema: a true/false key
    given 1 or "yes", a schedule key its kind does not read. For compose and each sweep job."""
    given = _override_values(overrides)
    _check_bools(cfg, given)
    schedule: Any = given
    for part in SCHEDULE_KEY.split("."):
        schedule = schedule.get(part) if isinstance(schedule, dict) else None
    _check_schedule_keys(cfg, list(schedule) if isinstance(schedule, dict) else [])


def _check_schedule_keys(cfg: DictConfig, keys: list[str]) -> None:
    """Of DAgger's beta schedule, only the keys its kind reads may be set: another kind's (decay under
    a linear schedule) would be ignored without a word."""
    kind = OmegaConf.select(cfg, f"{SCHEDULE_KEY}.kind", default=None)
    if kind not in SCHEDULE_FIELDS:
        return  # validate names an unknown kind
    unread = sorted(set(keys) - {"kind", *SCHEDULE_FIELDS[kind]})
    if unread:
        raise ConfigError(f"config key(s) {', '.join(f'{SCHEDULE_KEY}.{k}' for k in unread)}: the {kind} schedule does "
                          f"not read {'it' if len(unread) == 1 else 'them'} (it reads {', '.join(SCHEDULE_FIELDS[kind])})")


def unparsable(overrides: list[str] | tuple[str, ...], exc: ValueError) -> str:
    return f"overrides: {_clip(' '.join(overrides))}: {str(exc).splitlines()[0]}"


def _clip(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _override_values(overrides: list[str] | tuple[str, ...]) -> dict:
    """The overrides' keys and values as Hydra's parser reads them, nested as in the config."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    given: dict = {}
    for override in OverridesParser.create().parse_overrides(list(overrides)):
        if override.is_delete():
            continue
        *parents, leaf = override.key_or_group.split(".")
        node = given
        for part in parents:
            if not isinstance(node.get(part), dict):  # a group choice (env=default) before its keys
                node[part] = {}
            node = node[part]
        node[leaf] = override.value()
    return given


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


def load_params(path: Path = PARAMS_FILE, overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """params.yaml (as DVC sees it) with optional `key=value` overrides, validated."""
    bad = [o for o in overrides if "=" not in o or o.startswith("~")]
    if bad:
        raise ConfigError(f"overrides must look like key=value, got {', '.join(bad)}")
    # Hydra's `+key=` adds a key to a composition; a stage's keys are params.yaml's, which the schema names
    keys = [o.lstrip("+") for o in overrides]
    try:
        dotlist = OmegaConf.from_dotlist(keys)
    except (OmegaConfBaseException, yaml.YAMLError, ValueError) as exc:
        raise ConfigError(f"overrides {_clip(' '.join(overrides))}: {' '.join(str(exc).split())}") from None
    _refuse_group_choices(overrides, dotlist)
    if not path.exists():
        raise ConfigError(f"{path} not found: run `python -m pipeline.params` to compose it from conf/")
    regenerate = "regenerate it with `python -m pipeline.params [overrides]`"
    try:
        data = yaml.load(path.read_bytes(), Loader=yaml_loader())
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
    _check_schedule_keys(cfg, list(OmegaConf.select(cfg, SCHEDULE_KEY)))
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
        if group in config_groups() and not isinstance(dotlist.get(key.strip().lstrip('+')), DictConfig):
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


def run_config(cfg: DictConfig) -> RunConfig:
    """What every step of the seed `cfg.seed`'s run reads (hgd.protocol.RunConfig)."""
    return RunConfig(world(cfg), expert_setup(cfg), protocol(cfg), cfg.seed, ensemble(cfg), evaluation(cfg))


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
