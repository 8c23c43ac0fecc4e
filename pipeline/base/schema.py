"""The typed schema every config is checked against, built from hgd's own config dataclasses.

Each frozen hgd config dataclass gets a mutable OmegaConf-friendly twin with the dataclass's own
defaults (schema_of); RootSchema puts them together, one section per conf/ group, so a misspelt
key or a wrong type is refused at start, naming the key. Hydra composes conf/ onto them
(store_schemas).
"""

from __future__ import annotations

import dataclasses
import typing
from functools import cache
from typing import Any

from omegaconf import MISSING

from hgd.algorithms.methods import REGISTRY
from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.schedules import SCHEDULES
from hgd.evaluation.config import EvalConfig
from hgd.novice.ensemble import EnsembleConfig
from hgd.person.config import PERSON_KINDS, SessionConfig, input_type
from hgd.protocol import ExpertSetup, MethodSetup, ProtocolConfig
from hgd.world.config import WorldConfig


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
# where the `schedule` group's files put the beta schedule: under the method that reads one (DAgger;
# conf/schedule/*.yaml's @package names it too)
SCHEDULE_KEY = f"methods.{next(m for m, e in REGISTRY.items() if e.reads_schedule)}.schedule"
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

