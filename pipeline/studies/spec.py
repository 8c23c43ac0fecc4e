"""A condition study's spec (conf/study/*.yaml): its two-level factors, design, methods, seeds and
extra conditions, read and checked before any work.

A spec holds `seeds` (training seeds), `methods` (default: every registered method), `base`
(overrides every condition shares), `factors` (each with two levels, name: [overrides]; the first
listed is the "-" level), `design` (full: every combination; half: the 2^(k-1) fraction whose
last factor's level is the parity of the others') and `extra` conditions ({name, overrides,
methods}). Every condition composes before any work, so a bad key stops the study naming it.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import yaml
from omegaconf import DictConfig

from hgd.algorithms.methods import ALL_METHODS, method
from hgd.errors import ConfigError, HgdError
from pipeline.base import config as C
from pipeline.base.yaml_bounds import check_yaml_size

SPEC = C.CONF_DIR / "study" / "default.yaml"
FULL = C.CONF_DIR / "study" / "full.yaml"
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")  # a condition's name is its folder and an MLflow tag value


def read_spec(path: Path) -> dict:
    """The spec's mapping, with at least one seed; a missing, huge or malformed file is a ConfigError naming it."""
    if not path.exists():
        raise ConfigError(f"study spec {path} not found")
    try:
        text = path.read_text()
        check_yaml_size(text)  # an alias bomb or a huge file is refused before it is built
        spec = yaml.safe_load(text)
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f"study spec {path}: not valid YAML ({exc})") from None
    if not isinstance(spec, dict):
        raise ConfigError(f"study spec {path}: expected a mapping with `seeds` and `factors`")
    seeds = spec.get("seeds")
    if not isinstance(seeds, list) or not seeds or not all(type(s) is int and s >= 0 for s in seeds):
        raise ConfigError(f"study spec {path}: `seeds` must list at least one training seed (whole numbers >= 0), "
                          f"got {seeds!r}")
    for key, kind in (("factors", dict), ("base", list), ("extra", list), ("methods", list)):
        if spec.get(key) is not None and not isinstance(spec[key], kind):
            raise ConfigError(f"study spec {path}: `{key}` must be a {'mapping' if kind is dict else 'list'}, "
                              f"got {type(spec[key]).__name__}")
    return spec


def spec_methods(spec: dict) -> list[str]:
    methods = spec.get("methods") or list(ALL_METHODS)
    if not isinstance(methods, list) or not all(isinstance(m, str) for m in methods):
        raise ConfigError(f"study methods: expected a list of method names, got {methods!r}")
    return methods


def _overrides(key: str, value: object) -> None:
    """ConfigError naming the spec's `key` unless `value` is a list of override strings (a bare string would
    be read letter by letter, and Hydra's parser would complain of a letter, not of the key)."""
    if not isinstance(value, list) or not all(isinstance(o, str) for o in value):
        raise ConfigError(f"study spec `{key}`: expected a list of overrides such as [eval.starts=nominal], "
                          f"got {value!r}")


def conditions(spec: dict) -> list[dict]:
    """[{name, overrides, methods, levels}] of the spec's design and extras (names unique)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("factors", {}), dict):
        raise ConfigError("study spec: expected a mapping with `factors`")
    factors = spec.get("factors") or {}
    for f, levels in factors.items():
        if not isinstance(levels, dict) or len(levels) != 2:
            raise ConfigError(f"study factor {f!r}: needs exactly two levels (name: [overrides])")
        for lv, overrides in levels.items():
            _overrides(f"factors.{f}.{lv}", overrides)
    _overrides("base", spec.get("base") or [])
    design = spec.get("design", "full")
    if design not in ("full", "half"):
        raise ConfigError(f"study design must be full or half, got {design!r}")
    base, methods = list(spec.get("base") or []), spec_methods(spec)
    out = []
    names = list(factors)
    for combo in itertools.product((0, 1), repeat=len(names)) if names else ():
        if design == "half" and names and sum(combo[:-1]) % 2 != combo[-1]:
            continue
        levels = [list(factors[f])[k] for f, k in zip(names, combo)]
        overrides = base + [o for f, lv in zip(names, levels) for o in factors[f][lv]]
        out.append({"name": "-".join(map(str, levels)), "overrides": overrides, "methods": list(methods),
                    "levels": dict(zip(names, levels))})
    for extra in spec.get("extra") or []:
        if not isinstance(extra, dict) or "name" not in extra:
            raise ConfigError(f"study extra condition {extra!r}: needs a name")
        _overrides(f"extra.{extra['name']}.overrides", extra.get("overrides") or [])
        out.append({"name": str(extra["name"]), "overrides": base + list(extra.get("overrides") or []),
                    "methods": list(extra.get("methods") or methods), "levels": {}})
    if not out:
        raise ConfigError("the study has no condition: give factors or extra conditions")
    bad = [c["name"] for c in out if not NAME.fullmatch(c["name"])]
    if bad:
        raise ConfigError(f"study condition name(s) {', '.join(map(repr, bad))}: use letters, digits, _ . - "
                          "(a name is a folder and an MLflow tag)")
    seen = [c["name"] for c in out]
    twice = sorted({n for n in seen if seen.count(n) > 1})
    if twice:
        raise ConfigError(f"study conditions named twice: {', '.join(twice)}")
    return out


def compose_condition(cond: dict, seeds: list[int]) -> DictConfig:
    """The condition's validated config (its seeds and methods set: the report compares those); a bad
    override stops the study naming the condition."""
    try:
        for m in cond["methods"]:
            method(m)
        return C.compose([*cond["overrides"], f"protocol.seeds=[{','.join(map(str, seeds))}]",
                          f"protocol.methods=[{','.join(cond['methods'])}]", "tracking.enabled=false"])
    except HgdError as exc:
        raise ConfigError(f"study condition {cond['name']!r}: {exc}") from None


def spec_name(path: Path) -> str:
    """The spec's path from the repository root where it lies inside it."""
    resolved = path.resolve()
    return str(resolved.relative_to(C.ROOT)) if resolved.is_relative_to(C.ROOT) else str(path)


def describe(spec: dict, path: Path) -> dict:
    """The design in numbers, for the report's sentence on it (pipeline.reporting.study.designs_text)."""
    conds = conditions(spec)
    return {"spec": spec_name(path), "design": spec.get("design", "full"), "factors": list(spec.get("factors") or {}),
            "factorial": sum(1 for c in conds if c["levels"]), "extra": sum(1 for c in conds if not c["levels"]),
            "seeds": list(spec["seeds"]), "methods": spec_methods(spec)}


def designs(spec: dict, path: Path) -> dict:
    """{"this": this study's design, "full": conf/study/full.yaml's} (one entry where this study is the full one)."""
    out = {"this": describe(spec, path)}
    if FULL.exists() and path.resolve() != FULL.resolve():
        out["full"] = describe(read_spec(FULL), FULL)
    return out
