"""Each default once: hgd's config dataclasses hold every default; conf/ states only what differs.

conf/config.yaml composes each section onto its typed schema (pipeline.base.config's schema/*, built
from the dataclasses), so no conf/ YAML needs to restate a default for Hydra to know the key:
there is no exception list.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from omegaconf import OmegaConf

from pipeline.base import config as C


def _raw(path: Path) -> dict:
    return yaml.safe_load(path.read_text()) or {}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _merge(out[key], value) if both else value
    return out


def _inherited(path: Path) -> dict:
    """What a group file's defaults list brings from its siblings (smoke.yaml: paper.yaml's keys),
    then its own keys; a schema entry (/schema/...) brings the schema's defaults, counted apart."""
    data, out = _raw(path), {}
    for entry in data.get("defaults", []):
        if isinstance(entry, str) and entry != "_self_" and not entry.startswith("/"):
            out = _merge(out, _inherited(path.parent / f"{entry}.yaml"))
    return _merge(out, {k: v for k, v in data.items() if k != "defaults"})


def _schema_defaults(group: str, path: Path) -> dict:
    if group == "expert":
        kind = _inherited(path).get("kind", "simulated")
        return OmegaConf.to_container(OmegaConf.structured(C.EXPERT_SCHEMAS[kind]))  # type: ignore[return-value]
    schema = OmegaConf.to_container(OmegaConf.structured(C.RootSchema))
    if group == "schedule":  # its files are packaged at methods.dagger.schedule
        return schema["methods"]["dagger"]["schedule"]  # type: ignore[index]
    return schema[group]  # type: ignore[index]


def _restated(data: dict, base: dict, prefix: str) -> list[str]:
    """The keys of `data` that map to a field of `base` and state the value it already has."""
    out = []
    for key, value in data.items():
        if key == "defaults" or key not in base:
            continue
        if isinstance(value, dict) and isinstance(base[key], dict):
            out += _restated(value, base[key], f"{prefix}.{key}")
        elif value == base[key]:
            out.append(f"{prefix}.{key}: {value!r}")
    return out


def _group_files() -> list[tuple[str, Path]]:
    return [(group, path) for group in C.config_groups() for path in sorted((C.CONF_DIR / group).glob("*.yaml"))]


@pytest.mark.parametrize(("group", "path"), _group_files(), ids=lambda x: x.name if isinstance(x, Path) else x)
def test_no_conf_file_restates_a_default(group: str, path: Path):
    """A key's value must differ from what it would be without it: the dataclass default, or, in a
    file built on a sibling (smoke.yaml on paper.yaml, ideal.yaml on human.yaml), the sibling's."""
    data = _raw(path)
    base: dict[str, Any] = _schema_defaults(group, path)
    for entry in data.get("defaults", []):
        if isinstance(entry, str) and entry != "_self_" and not entry.startswith("/"):
            base = _merge(base, _inherited(path.parent / f"{entry}.yaml"))
    assert _restated(data, base, group) == [], f"{path.relative_to(C.CONF_DIR)} restates defaults"


def test_the_root_config_holds_no_section_of_settings():
    """The robot-gated methods' settings are RobotGateConfig's (hgd.algorithms.gates), not restated."""
    data = _raw(C.CONF_DIR / "config.yaml")
    root = OmegaConf.to_container(OmegaConf.structured(C.RootSchema))
    assert _restated({k: v for k, v in data.items() if k not in ("defaults", "hydra")}, root, "") == []
    assert "robot" not in data


def test_every_schema_key_takes_an_override_though_no_yaml_states_it():
    """The schema under each section makes a key no YAML names exist for Hydra (no `+` needed)."""
    cfg = C.compose(["env.lane_width=3.5", "eval.tau_multiple=3", "methods.thriftydagger.robot.alpha=0.05", "tracking.enabled=false",
                     "novice.members=3", "methods.dagger.schedule.decay=0.7", "expert.gate.max_heading=0.35"])
    assert (cfg.env.lane_width, cfg.eval.tau_multiple, cfg.methods.thriftydagger.robot.alpha) == (3.5, 3.0, 0.05)
    assert (cfg.tracking.enabled, cfg.novice.members, cfg.methods.dagger.schedule.decay) == (False, 3, 0.7)
    assert cfg.expert.gate.max_heading == 0.35
    keyboard = C.compose(["expert=keyboard", "expert.input.dead_band=0.2", "expert.session.realtime=false"])
    assert keyboard.expert.input.dead_band == 0.2 and keyboard.expert.session.realtime is False


def test_a_detector_of_restated_defaults_finds_one():
    base = {"lane_width": 3.0, "gate": {"ttc": 2.5, "min_hold": 1.0}}
    assert _restated({"lane_width": 3, "gate": {"ttc": 2.5, "min_hold": 2.0}}, base, "x") == ["x.lane_width: 3",
                                                                                              "x.gate.ttc: 2.5"]
