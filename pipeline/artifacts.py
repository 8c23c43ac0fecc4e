"""Where the pipeline's artifacts live, and how they are written: atomically.

Every artifact is written to a temporary file in its folder and renamed into place,
so a killed stage leaves either the previous artifact or the new one, never half of
one; rerunning the stage completes it.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgd.algorithms.records import Records
from hgd.errors import DataError, HgdError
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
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
    """The artifact tree under one root (outputs/ for DVC, a job folder for a sweep)."""

    root: Path

    # seed stage: D_BC; train stage on it: N_1
    @property
    def seed_dir(self) -> Path:
        return self.root / "seed"

    def dataset(self, method: str | None, epoch: int) -> Path:
        """D after `epoch` epochs of `method` (epoch 0: D_BC, shared by every method)."""
        return self.seed_dir / "dataset.npz" if epoch == 0 else self.epoch_dir(method, epoch) / "dataset.npz"

    def novice(self, method: str | None, epoch: int) -> Path:
        """N_{epoch+1}, trained on dataset(method, epoch) (epoch 0: N_1, shared)."""
        return self.seed_dir / "novice.safetensors" if epoch == 0 else self.epoch_dir(method, epoch) / "novice.safetensors"

    def method_dir(self, method: str) -> Path:
        return self.root / method

    def rollout(self, method: str, epoch: int) -> Path:
        return self.epoch_dir(method, epoch) / "rollout.npz"

    def epoch_dir(self, method: str | None, epoch: int) -> Path:
        return self.method_dir(str(method)) / f"epoch_{epoch}"

    def threshold(self) -> Path:
        # outside outputs/hgdagger/, which the stage reads as one directory
        return self.root / "threshold" / "tau.json"

    def evaluation(self, method: str) -> Path:
        return self.root / "eval" / method

    @property
    def risk_dir(self) -> Path:
        return self.root / "eval" / "risk"

    @property
    def compare(self) -> Path:
        return self.root / "eval" / "compare.json"

    @property
    def report_dir(self) -> Path:
        return self.root / "report"

    def metrics(self, stage: str) -> Path:
        return self.root / "metrics" / f"{stage}.json"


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


def read_json(path: Path, made_by: str, keys: tuple[str, ...] = ()) -> Any:
    """A JSON artifact; `keys` it must hold (a truncated or foreign file is refused by name)."""
    _require(path, made_by)
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({exc}); rerun the {made_by} stage") from None
    missing = [k for k in keys if not isinstance(data, dict) or k not in data]
    if missing:
        raise DataError(f"{path}: lacks {', '.join(missing)}; rerun the {made_by} stage")
    return data


def _read_npz(path: Path, made_by: str, build):
    """Parse an .npz artifact with `build(npz)`, naming the file if it is truncated or foreign."""
    _require(path, made_by)
    try:
        with np.load(path, allow_pickle=False) as npz:
            return build(npz)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: unreadable ({type(exc).__name__}: {exc}); rerun the {made_by} stage") from None


# -- evaluation arrays: drives (trajectories, steering) and risk maps ------------------
_DRIVE_FIELDS = ("states", "actions", "doubts", "collision_start", "departure_start", "off_road", "distance")


def drives_to_bytes(drives: list) -> bytes:
    """Drives (hgd.evaluation.driving.Drive) as one .npz: fields and obstacles per drive."""
    arrays: dict[str, np.ndarray] = {"count": np.array(len(drives)), "dt": np.array(drives[0].dt if drives else 0.1)}
    for i, d in enumerate(drives):
        for name in _DRIVE_FIELDS:
            arrays[f"{i}.{name}"] = getattr(d, name)
        arrays[f"{i}.obstacles"] = d.layout.as_array()
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def read_drives(path: Path, world: WorldConfig, made_by: str) -> list:
    from hgd.evaluation.driving import Drive

    def build(npz):
        return [
            Drive(**{name: npz[f"{i}.{name}"] for name in _DRIVE_FIELDS}, dt=float(npz["dt"]),
                  layout=WorldLayout(npz[f"{i}.obstacles"], world))
            for i in range(int(npz["count"]))
        ]

    return _read_npz(path, made_by, build)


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
