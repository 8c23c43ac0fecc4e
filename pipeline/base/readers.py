"""Reading the pipeline's artifacts: each reader refuses a missing, truncated, foreign or hand-edited
file by name, saying which stage makes it (a MissingArtifact or DataError, exit 2 from a command).

That stage is `made_by`: its name, or a function that words it (pipeline.stages.made_by, which plans the
whole DAG to find it), called only when a message needs it."""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hgd.algorithms.critic import RiskCritic
from hgd.algorithms.records import Records
from hgd.errors import DataError, HgdError
from hgd.experts.gate import GateConfig
from hgd.novice.ensemble import Ensemble
from hgd.validate import from_mapping
from hgd.world.geometry import OBS_DIM


class MissingArtifact(HgdError):
    """An upstream artifact is absent: the message says which stage makes it."""


MadeBy = str | Callable[[], str]  # the stage that makes a file, or a function that words it (for a message)


def _stage(made_by: MadeBy) -> str:
    return made_by() if callable(made_by) else made_by


def read_records(path: Path, made_by: MadeBy) -> Records:
    _require(path, made_by)
    return Records.from_bytes(path.read_bytes(), source=str(path))


def read_critic(path: Path, made_by: MadeBy) -> RiskCritic:
    """A risk critic checkpoint (an .npz read without pickle: no code runs on load)."""
    _require(path, made_by)
    return RiskCritic.from_bytes(path.read_bytes(), source=str(path))


def read_novice(path: Path, made_by: MadeBy) -> Ensemble:
    _require(path, made_by)
    try:
        return Ensemble.from_bytes(path.read_bytes(), expected_obs_dim=OBS_DIM)
    except HgdError as exc:
        raise type(exc)(f"{path}: {exc}") from None


def _require(path: Path, made_by: MadeBy) -> None:
    if not path.exists():
        raise MissingArtifact(f"{path} is missing: run the {_stage(made_by)} stage first")


JsonType = type | tuple[type, ...]
_JSON_NAMES = {dict: "an object", list: "a list", str: "a string", bool: "true or false", int: "a whole number",
               float: "a finite number", type(None): "null"}


def _json_is(value: Any, kind: type) -> bool:
    """JSON's types as Python reads them: a bool is no number, float is any finite number."""
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def read_json(path: Path, made_by: MadeBy, keys: tuple[str, ...] = (), types: dict[str, JsonType] | None = None,
              check: Callable[[dict], str | None] | None = None) -> Any:
    """A JSON artifact, refused by name (a DataError saying to rerun `made_by`) where it is truncated,
    foreign or hand-edited: it must be an object holding `keys` and the keys of `types`, each of
    those of its type(s) there (dict, list, str, bool; int: a whole number; float: any finite
    number; type(None): null; a bool is neither number), and `check(data)`, where given, returns
    what else is wrong with it (None: nothing)."""
    _require(path, made_by)

    def rerun() -> str:
        return f"rerun the {_stage(made_by)} stage"

    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError is a ValueError, as is a 5000-digit number
        raise DataError(f"{path}: not valid JSON ({exc}); {rerun()}") from None
    except RecursionError:
        raise DataError(f"{path}: nested too deeply to be an artifact; {rerun()}") from None
    except OSError as exc:
        raise DataError(f"{path}: unreadable ({exc.strerror or exc}); {rerun()}") from None
    types = types or {}
    required = (*keys, *(k for k in types if k not in keys))
    if required and not isinstance(data, dict):
        raise DataError(f"{path}: holds {_JSON_NAMES.get(type(data), type(data).__name__)}, not an object; {rerun()}")
    missing = [k for k in required if k not in data]
    if missing:
        raise DataError(f"{path}: lacks {', '.join(missing)}; {rerun()}")
    for key, kinds in types.items():
        kinds = kinds if isinstance(kinds, tuple) else (kinds,)
        if not any(_json_is(data[key], kind) for kind in kinds):
            wanted = " or ".join(_JSON_NAMES.get(kind, kind.__name__) for kind in kinds)
            raise DataError(f"{path}: {key} must be {wanted}, got {data[key]!r}; {rerun()}")
    problem = None if check is None else check(data)
    if problem:
        raise DataError(f"{path}: {problem}; {rerun()}")
    return data


# the largest threshold a file may hold: a doubt is the norm of the members' action variances, and
# actions within the car's limits (steering within +-0.5 rad, acceleration within [-6, 3] m/s^2) vary
# by at most 20.25 (m/s^2)^2; 1e3 refuses a forged 1e308 before a grid of multiples overflows
TAU_MAX = 1e3


def read_tau(path: Path, made_by: MadeBy = "threshold") -> float | None:
    """The learned threshold tau of a threshold file (pipeline/threshold.py writes it): a finite
    number >= 0, or None where the file says this seed has none -- `"tau": null` with
    `"interventions": 0` and a note (HG-DAgger's gate never fired, so there is no log to average).
    Anything else (null without that, a string, a negative or non-finite number, a broken file)
    is a DataError naming the file."""

    def check(data: dict) -> str | None:
        tau = data["tau"]
        if tau is None:
            fired = data.get("interventions")
            never_fired = _json_is(fired, int) and fired == 0
            if not never_fired or not isinstance(data.get("note"), str) or not data["note"].strip():
                return ("tau is null, but the file does not say why (a seed has no tau only when the gate never "
                        "fired: interventions 0 and a note)")
            return None
        if not 0 < tau <= TAU_MAX:
            return (f"tau must lie in (0, {TAU_MAX:g}] (a mean of ensemble doubts at takeovers, each above 0 and, for "
                    f"actions within the car's limits, far below {TAU_MAX:g}), got {tau!r}")
        return None

    data = read_json(path, made_by, types={"tau": (float, type(None))}, check=check)
    return None if data["tau"] is None else float(data["tau"])


def read_permitted(path: Path, made_by: MadeBy = "permitted") -> tuple[GateConfig, dict]:
    """The permitted stage's file: (the fitted gate settings, every limit a number; the file's content)."""
    def check(data: dict) -> str | None:
        if not 0 <= data["expert_outside_p"] <= 1:
            return f"expert_outside_p must be a share in [0, 1], got {data['expert_outside_p']!r}"
        try:
            gate = from_mapping(GateConfig, data["gate"], "gate")
        except HgdError as exc:
            return str(exc)
        return None if not gate.unset() else f"gate leaves {', '.join(gate.unset())} unfitted"

    data = read_json(path, made_by, types={"gate": dict, "fitted": list, "expert_outside_p": float, "steps": int,
                                           "outside": int, "max_abs_heading": float}, check=check)
    return from_mapping(GateConfig, data["gate"], "gate"), data


def read_npz(path: Path, made_by: MadeBy, build: Callable[[Any], Any]) -> Any:
    """Parse an .npz artifact with `build(npz)`, naming the file if it is truncated or foreign."""
    _require(path, made_by)
    try:
        with np.load(path, allow_pickle=False) as npz:
            return build(npz)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: unreadable ({type(exc).__name__}: {exc}); rerun the {_stage(made_by)} stage") from None


# -- evaluation arrays: risk maps (test drives are Records: read_records) -------------
