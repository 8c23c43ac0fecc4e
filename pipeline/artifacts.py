"""Where the pipeline's artifacts live, and how they are written: atomically.

Every artifact is written to a temporary file in its folder and renamed into place,
so a killed stage leaves either the previous artifact or the new one, never half of
one; rerunning the stage completes it.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hgd.algorithms.records import Records
from hgd.errors import DataError, HgdError, StorageError
from hgd.novice.ensemble import Ensemble
from hgd.world.config import WorldConfig
from hgd.world.geometry import OBS_DIM
from hgd.world.layout import Layout as WorldLayout


class MissingArtifact(HgdError):
    """An upstream artifact is absent: the message says which stage makes it."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp's files are owner-only


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path` and rename it into place: `path` holds the
    old bytes or the new ones, never half. What the operating system refuses (no permission, a
    full disk, a file where the folder should be) is a StorageError naming `path`."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise StorageError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise StorageError(f"cannot write {path}: {exc.strerror or exc}") from None
        raise


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN/inf: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value


def write_json(path: Path, data: Any) -> None:
    write_bytes(path, (json.dumps(_finite_or_none(data), indent=2, sort_keys=True) + "\n").encode())


def write_text(path: Path, text: str) -> None:
    write_bytes(path, text.encode())


@dataclass(frozen=True)
class Layout:
    """The artifact tree under one root (outputs/ for DVC, a job folder for a sweep).

    Every stage output is one folder holding one file per training seed (seed_<s>.npz, ...),
    so a DVC stage that runs every seed has one output and each seed's artifacts stay
    apart. A Layout with `seed` set names that seed's files; `for_seed(s)` gives it.
    """

    root: Path
    seed: int | None = None

    def for_seed(self, seed: int) -> Layout:
        return replace(self, seed=int(seed))

    def _own(self, folder: Path, suffix: str = "") -> Path:
        if self.seed is None:
            raise ValueError("this Layout names no training seed: use layout.for_seed(s)")
        return folder / f"seed_{self.seed}{suffix}"

    # -- one folder per stage output, every seed's file inside ---------------------------
    def datasets_dir(self, method: str | None, epoch: int) -> Path:
        """D after `epoch` epochs of `method` (epoch 0: D_BC, shared by every method)."""
        return self.root / "seed" / "datasets" if epoch == 0 else self.epoch_dir(method, epoch) / "datasets"

    def novices_dir(self, method: str | None, epoch: int) -> Path:
        """N_{epoch+1}, trained on datasets_dir(method, epoch) (epoch 0: N_1, shared)."""
        return self.root / "seed" / "novices" if epoch == 0 else self.epoch_dir(method, epoch) / "novices"

    def rollouts_dir(self, method: str, epoch: int) -> Path:
        return self.epoch_dir(method, epoch) / "rollouts"

    def method_dir(self, method: str) -> Path:
        return self.root / method

    def epoch_dir(self, method: str | None, epoch: int) -> Path:
        return self.method_dir(str(method)) / f"epoch_{epoch}"

    @property
    def threshold_dir(self) -> Path:
        # outside outputs/hgdagger/, which the stage reads as one directory
        return self.root / "threshold"

    def evaluation_dir(self, method: str) -> Path:
        return self.root / "eval" / method

    # risk and compare live beside eval/, which holds only the methods' folders: compare and the
    # report read eval/ as one directory (DVC cannot list a folder per configured method)
    @property
    def risk_root(self) -> Path:
        return self.root / "risk"

    @property
    def compare_root(self) -> Path:
        return self.root / "compare"

    def fallback_dir(self, method: str) -> Path:
        return self.root / "fallback" / method

    # -- one seed's files ------------------------------------------------------------------
    def dataset(self, method: str | None, epoch: int) -> Path:
        return self._own(self.datasets_dir(method, epoch), ".npz")

    def novice(self, method: str | None, epoch: int) -> Path:
        return self._own(self.novices_dir(method, epoch), ".safetensors")

    def rollout(self, method: str, epoch: int) -> Path:
        return self._own(self.rollouts_dir(method, epoch), ".npz")

    def threshold(self) -> Path:
        return self._own(self.threshold_dir, ".json")

    def evaluation(self, method: str) -> Path:
        """This seed's folder of `method`'s evaluation (curve.json, final.json, drives.npz)."""
        return self._own(self.evaluation_dir(method))

    def fallback(self, method: str) -> Path:
        """This seed's fallback evaluation of `method`'s final novice (fallback.json)."""
        return self._own(self.fallback_dir(method)) / "fallback.json"

    @property
    def risk_dir(self) -> Path:
        return self._own(self.risk_root)

    @property
    def compare(self) -> Path:
        return self._own(self.compare_root) / "compare.json"

    @property
    def expert_drives(self) -> Path:
        return self._own(self.compare_root) / "expert_drives.npz"

    # -- across seeds --------------------------------------------------------------------
    @property
    def report_dir(self) -> Path:
        return self.root / "report"

    def metrics(self, stage: str) -> Path:
        """A stage's metrics, every seed's (DVC metrics: identical runs give identical files)."""
        return self.root / "metrics" / f"{stage}.json"

    def timings(self, stage: str) -> Path:
        """A stage's wall times (not a DVC output: they differ on every run)."""
        return self.root / "timings" / f"{stage}.json"

    @property
    def tracking_record(self) -> Path:
        """The track stage's record of the MLflow run it logged (not in git: every clone logs its own)."""
        return self.root / "tracking" / "run.json"


def read_records(path: Path, made_by: str) -> Records:
    _require(path, made_by)
    return Records.from_bytes(path.read_bytes(), source=str(path))


def read_novice(path: Path, made_by: str) -> Ensemble:
    _require(path, made_by)
    try:
        return Ensemble.from_bytes(path.read_bytes(), expected_obs_dim=OBS_DIM)
    except HgdError as exc:
        raise type(exc)(f"{path}: {exc}") from None


def _require(path: Path, made_by: str) -> None:
    if not path.exists():
        raise MissingArtifact(f"{path} is missing: run the {made_by} stage first")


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


def read_json(path: Path, made_by: str, keys: tuple[str, ...] = (), types: dict[str, JsonType] | None = None,
              check: Callable[[dict], str | None] | None = None) -> Any:
    """A JSON artifact, refused by name (a DataError saying to rerun `made_by`) where it is truncated,
    foreign or hand-edited: it must be an object holding `keys` and the keys of `types`, each of
    those of its type(s) there (dict, list, str, bool; int: a whole number; float: any finite
    number; type(None): null; a bool is neither number), and `check(data)`, where given, returns
    what else is wrong with it (None: nothing)."""
    _require(path, made_by)
    rerun = f"rerun the {made_by} stage"
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({exc}); {rerun}") from None
    except OSError as exc:
        raise DataError(f"{path}: unreadable ({exc.strerror or exc}); {rerun}") from None
    types = types or {}
    required = (*keys, *(k for k in types if k not in keys))
    if required and not isinstance(data, dict):
        raise DataError(f"{path}: holds {_JSON_NAMES.get(type(data), type(data).__name__)}, not an object; {rerun}")
    missing = [k for k in required if k not in data]
    if missing:
        raise DataError(f"{path}: lacks {', '.join(missing)}; {rerun}")
    for key, kinds in types.items():
        kinds = kinds if isinstance(kinds, tuple) else (kinds,)
        if not any(_json_is(data[key], kind) for kind in kinds):
            wanted = " or ".join(_JSON_NAMES.get(kind, kind.__name__) for kind in kinds)
            raise DataError(f"{path}: {key} must be {wanted}, got {data[key]!r}; {rerun}")
    problem = None if check is None else check(data)
    if problem:
        raise DataError(f"{path}: {problem}; {rerun}")
    return data


def read_tau(path: Path, made_by: str = "threshold") -> float | None:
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
        if tau < 0:
            return f"tau must be >= 0 (a mean of ensemble doubts), got {tau!r}"
        return None

    data = read_json(path, made_by, types={"tau": (float, type(None))}, check=check)
    return None if data["tau"] is None else float(data["tau"])


def _read_npz(path: Path, made_by: str, build):
    """Parse an .npz artifact with `build(npz)`, naming the file if it is truncated or foreign."""
    _require(path, made_by)
    try:
        with np.load(path, allow_pickle=False) as npz:
            return build(npz)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: unreadable ({type(exc).__name__}: {exc}); rerun the {made_by} stage") from None


# -- evaluation arrays: risk maps (test drives are Records: read_records) -------------
def risk_map_to_bytes(risk) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, xs=risk.xs, ys=risk.ys, doubt=risk.doubt, occupied=risk.occupied,
                        obstacles=risk.layout.as_array(), ego_pose=np.asarray(risk.ego_pose, dtype=np.float64),
                        samples=risk.samples, sample_doubts=risk.sample_doubts, resolution=np.array(risk.resolution),
                        **({} if risk.interpolated is None else {"interpolated": risk.interpolated}))
    return buffer.getvalue()


def read_risk_map(path: Path, world: WorldConfig, made_by: str):
    from hgd.evaluation.riskmap import RiskMap

    def build(npz):
        return RiskMap(xs=npz["xs"], ys=npz["ys"], doubt=npz["doubt"], occupied=npz["occupied"],
                       layout=WorldLayout(npz["obstacles"], world), ego_pose=tuple(float(v) for v in npz["ego_pose"]),
                       samples=npz["samples"], sample_doubts=npz["sample_doubts"], resolution=float(npz["resolution"]),
                       interpolated=npz["interpolated"] if "interpolated" in npz.files else None)

    return _read_npz(path, made_by, build)
