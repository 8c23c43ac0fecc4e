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
from dataclasses import dataclass, replace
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

    @property
    def risk_root(self) -> Path:
        return self.root / "eval" / "risk"

    @property
    def compare_root(self) -> Path:
        return self.root / "eval" / "compare"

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
