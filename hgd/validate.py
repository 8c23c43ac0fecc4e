"""Range checks shared by hgd's config dataclasses.

A number field is declared `number(default, low, high)`: its range travels in the field's
metadata, and `check_ranges(config, section)` checks every such field, naming the key
`section.field`. A field annotated `int` must hold an integer (a bool is neither an integer
nor a number here), one annotated `X | None` may also be None. `check_number` checks one
value (an entry of a tuple field, say) the same way. A field typed as a config dataclass is a
section of its own (EvalConfig's eval.safety, say): `from_mapping` builds it from its own mapping,
and it checks its own fields, naming them by their full key (eval.safety.samples).
"""

from __future__ import annotations

import math
import numbers
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import field, fields, is_dataclass
from functools import cache
from typing import Any, NamedTuple, TypeVar

from hgd.errors import ConfigError

SEED_MAX = 2**31 - 1  # a seed setting lies in [0, 2**31 - 1]: seeds are drawn and derived below 2**31


class Range(NamedTuple):
    """[low, high], either end open when asked: (low, high], [low, high), (low, high)."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def holds(self, value: float) -> bool:
        above = value > self.low or (value == self.low and not self.low_open)
        below = value < self.high or (value == self.high and not self.high_open)
        return above and below

    def __str__(self) -> str:
        return f"{'(' if self.low_open else '['}{_text(self.low)}, {_text(self.high)}{')' if self.high_open else ']'}"


def _text(bound: float) -> str:
    return f"{bound:g}" if isinstance(bound, float) else str(bound)


def number(default: Any, low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> Any:
    """A number field with its range (closed unless an end is open), checked by check_ranges."""
    return field(default=default, metadata={"range": Range(low, high, low_open, high_open)})


def check_number(key: str, value: object, bounds: Range, *, integer: bool = False) -> None:
    """ConfigError naming `key` unless `value` is a finite number (an integer if asked) in `bounds`."""
    if integer:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
    elif isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a finite number, got {value!r}")
    if not bounds.holds(value):  # type: ignore[arg-type]
        raise ConfigError(f"{key} must lie in {bounds}, got {value!r}")


def check_ranges(config: Any, section: str) -> None:
    """Every `number` field of a config dataclass in its range, else ConfigError naming `section.field`."""
    kinds = annotated_kinds(type(config))
    for f in fields(config):
        bounds = f.metadata.get("range")
        if bounds is None:
            continue
        value = getattr(config, f.name)
        if value is None and type(None) in kinds[f.name]:
            continue
        check_number(f"{section}.{f.name}", value, bounds, integer=int in kinds[f.name] and float not in kinds[f.name])


@cache
def annotated_kinds(cls: type) -> dict[str, frozenset[Any]]:
    """Each field's annotated types: {int} for `int`, {float, NoneType} for `float | None`
    (an annotation that does not resolve gives no types)."""
    try:
        hints = typing.get_type_hints(cls)
    except (NameError, TypeError):
        hints = {}
    out = {}
    for f in fields(cls):
        kind = hints.get(f.name)
        union = typing.get_origin(kind) in (typing.Union, types.UnionType)
        out[f.name] = frozenset(typing.get_args(kind) if union else {kind} - {None})
    return out


T = TypeVar("T")


def from_mapping(cls: type[T], values: Mapping[str, Any] | T | None, section: str) -> T:
    """Build a config dataclass from a mapping, naming any unknown key (typos stop here)."""
    if values is None:
        return cls()
    if isinstance(values, cls):
        return values
    if not isinstance(values, Mapping):
        raise ConfigError(f"{section} must be a mapping or {cls.__name__}, got {type(values).__name__}")
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown {section} setting(s): {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    numeric = numeric_fields(cls)
    for k, v in values.items():
        if k in numeric and isinstance(v, bool):  # bool is an int to Python, not a number to a setting
            raise ConfigError(f"{section}.{k} must be a number, got {v!r}")
    sections = section_fields(cls)
    # a section (a field typed as one config dataclass) is built from its own mapping, its errors naming
    # their keys `section.field.key`
    converted = {k: from_mapping(sections[k], v, f"{section}.{k}") if k in sections
                 else tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return cls(**converted)
    except ConfigError as exc:  # the dataclass names its field; the caller knows the section it sits in
        raise ConfigError(full_paths(str(exc), section, known - set(sections))) from None


def full_paths(message: str, section: str, names: set[str]) -> str:
    """`message` with every mention of a field (bare, or after a short prefix such as `gate.`)
    written as its full key path `section.field`."""
    pattern = r"(?<![\w.])(?:[a-z_]+\.)*(" + "|".join(sorted(map(re.escape, names), key=len, reverse=True)) + r")\b"
    return re.sub(pattern, lambda m: f"{section}.{m.group(1)}", message)


@cache
def section_fields(cls: type) -> dict[str, type]:
    """The fields of a config dataclass typed as one config dataclass (its sections): name -> that class."""
    out = {}
    for name, kinds in annotated_kinds(cls).items():
        (kind,) = kinds if len(kinds) == 1 else (None,)
        if isinstance(kind, type) and is_dataclass(kind):
            out[name] = kind
    return out


def numeric_fields(cls: type) -> frozenset[str]:
    """The fields of a config dataclass typed as numbers (int or float, possibly optional)."""
    return frozenset(name for name, kinds in annotated_kinds(cls).items() if kinds & {int, float} and bool not in kinds)
