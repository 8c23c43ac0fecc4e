"""Rollout records: one row per environment step, and the datasets made of them.

One format serves every method, the seed data, the aggregate D and person-collected
data. Columns (T rows):

  obs              float32 (T, 7)  the novice's observation o_t
  expert_action    float32 (T, 2)  the expert's (simulated or real person's) command: the label
  novice_action    float32 (T, 2)  the novice's command (NaN when no novice was driving)
  executed_action  float32 (T, 2)  what the car executed (after the env's clip)
  expert_in_control bool   (T,)    the expert's action was executed
  labelled         bool    (T,)    (obs, expert_action) belongs to D
  takeover         bool    (T,)    the expert took control at this step (HG-DAgger)
  doubt            float32 (T,)    the novice's doubt d_N(o_t) (NaN without a novice)
  state            float64 (T, 4)  full state x_t = (x, y, theta, speed)
  collision_start, departure_start, off_road  bool (T,)  events of the step taken from x_t
  distance         float32 (T,)    metres driven in that step
  epoch            int32   (T,)    0 for the BC seed data, i for epoch i
  rollout          int32   (T,)    rollout index within its collection
  seed             int64   (T,)    the road's seed

On disk (`to_bytes`/`from_bytes`) it is an uncompressed .npz with a JSON header
holding the schema version and a SHA-256 of every column, so a truncated or
corrupted file is refused rather than half-read.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hgd.errors import DataError
from hgd.world.geometry import ACT_DIM, OBS_DIM

SCHEMA_VERSION = 1

COLUMNS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "obs": (np.dtype(np.float32), (OBS_DIM,)),
    "expert_action": (np.dtype(np.float32), (ACT_DIM,)),
    "novice_action": (np.dtype(np.float32), (ACT_DIM,)),
    "executed_action": (np.dtype(np.float32), (ACT_DIM,)),
    "expert_in_control": (np.dtype(bool), ()),
    "labelled": (np.dtype(bool), ()),
    "takeover": (np.dtype(bool), ()),
    "doubt": (np.dtype(np.float32), ()),
    "state": (np.dtype(np.float64), (4,)),
    "collision_start": (np.dtype(bool), ()),
    "departure_start": (np.dtype(bool), ()),
    "off_road": (np.dtype(bool), ()),
    "distance": (np.dtype(np.float32), ()),
    "epoch": (np.dtype(np.int32), ()),
    "rollout": (np.dtype(np.int32), ()),
    "seed": (np.dtype(np.int64), ()),
}


@dataclass(frozen=True)
class Records:
    obs: np.ndarray
    expert_action: np.ndarray
    novice_action: np.ndarray
    executed_action: np.ndarray
    expert_in_control: np.ndarray
    labelled: np.ndarray
    takeover: np.ndarray
    doubt: np.ndarray
    state: np.ndarray
    collision_start: np.ndarray
    departure_start: np.ndarray
    off_road: np.ndarray
    distance: np.ndarray
    epoch: np.ndarray
    rollout: np.ndarray
    seed: np.ndarray

    def __post_init__(self) -> None:
        n = None
        for name, (dtype, shape) in COLUMNS.items():
            value = np.asarray(getattr(self, name))
            if value.ndim != 1 + len(shape) or value.shape[1:] != shape:
                raise DataError(f"records column {name!r} must have shape (T, {', '.join(map(str, shape))}) got {value.shape}".replace("(T, )", "(T,)"))
            if n is None:
                n = value.shape[0]
            elif value.shape[0] != n:
                raise DataError(f"records column {name!r} has {value.shape[0]} rows, expected {n} like 'obs'")
            object.__setattr__(self, name, value.astype(dtype, copy=False))

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    # -- construction -----------------------------------------------------------------
    @classmethod
    def empty(cls) -> Records:
        return cls(**{name: np.empty((0, *shape), dtype) for name, (dtype, shape) in COLUMNS.items()})

    @classmethod
    def concatenate(cls, parts: list[Records]) -> Records:
        if not parts:
            return cls.empty()
        return cls(**{name: np.concatenate([getattr(p, name) for p in parts]) for name in COLUMNS})

    def select(self, mask: np.ndarray) -> Records:
        return Records(**{name: getattr(self, name)[mask] for name in COLUMNS})

    def labelled_only(self) -> Records:
        return self.select(self.labelled)

    # -- views ------------------------------------------------------------------------
    @property
    def n_labels(self) -> int:
        return int(self.labelled.sum())

    def training_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(observations, expert labels) of the labelled rows, checked finite."""
        rows = self.labelled_only()
        if len(rows) == 0:
            raise DataError("dataset has no labelled rows to train on")
        for name in ("obs", "expert_action"):
            values = getattr(rows, name)
            bad = ~np.isfinite(values).all(axis=1)
            if bad.any():
                raise DataError(f"dataset column {name!r} has non-finite values (first at labelled row {int(np.argmax(bad))})")
        return rows.obs, rows.expert_action

    def interventions(self) -> np.ndarray:
        """The intervention log I: the novice's doubt at every takeover, in collection order."""
        return self.doubt[self.takeover]

    def summary(self) -> dict[str, Any]:
        return {
            "rows": len(self),
            "labels": self.n_labels,
            "expert_share": float(self.expert_in_control.mean()) if len(self) else 0.0,
            "takeovers": int(self.takeover.sum()),
            "collisions": int(self.collision_start.sum()),
            "departures": int(self.departure_start.sum()),
            "metres": float(self.distance.sum(dtype=np.float64)),
            "rollouts": int(len(np.unique(np.stack([self.epoch, self.rollout], axis=1), axis=0))) if len(self) else 0,
        }

    # -- serialisation -----------------------------------------------------------------
    def to_bytes(self) -> bytes:
        arrays = {name: np.ascontiguousarray(getattr(self, name)) for name in COLUMNS}
        header = {
            "schema_version": SCHEMA_VERSION,
            "rows": len(self),
            "sha256": {name: hashlib.sha256(a.tobytes()).hexdigest() for name, a in arrays.items()},
        }
        buffer = io.BytesIO()
        np.savez(buffer, __header__=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8), **arrays)
        return buffer.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "records") -> Records:
        """Parse `to_bytes` output; `source` (e.g. a file name) goes into error messages."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                header = json.loads(bytes(npz["__header__"]).decode())
                arrays = {name: npz[name] for name in npz.files if name != "__header__"}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
            raise DataError(f"{source}: not a readable hgd records file ({exc})") from None
        if not isinstance(header, dict) or not isinstance(header.get("sha256"), dict):
            raise DataError(f"{source}: records header is malformed (not written by hgd?)")
        version = header.get("schema_version")
        if version != SCHEMA_VERSION:
            raise DataError(f"{source}: records schema version {version!r}, this hgd reads {SCHEMA_VERSION}")
        missing = sorted(set(COLUMNS) - set(arrays))
        if missing:
            raise DataError(f"{source}: records lack column(s) {', '.join(missing)}")
        for name in COLUMNS:
            digest = hashlib.sha256(np.ascontiguousarray(arrays[name]).tobytes()).hexdigest()
            if digest != header["sha256"].get(name):
                raise DataError(f"{source}: column {name!r} fails its checksum (corrupted or truncated file)")
        records = cls(**{name: arrays[name] for name in COLUMNS})
        if len(records) != header.get("rows"):
            raise DataError(f"{source}: header says {header.get('rows')} rows, found {len(records)}")
        return records


assert [f.name for f in fields(Records)] == list(COLUMNS), "Records fields and COLUMNS must agree"
