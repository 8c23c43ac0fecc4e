"""Rollout records: one row per environment step, and the datasets made of them.

One format serves every method, the seed data, the aggregate D and person-collected
data. The columns (T rows each) are declared once, as the fields of Records below, each with its
dtype, the shape of one row and what it holds; COLUMNS ({name: (dtype, row shape)}) is derived
from them, and every writer (hgd.algorithms.rollout.collect through RecordsBuilder) and reader
goes through them.

On disk (`to_bytes`/`from_bytes`) it is an uncompressed .npz with a JSON header
holding the schema version and a SHA-256 of every column, so a truncated or
corrupted file is refused rather than half-read.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from hgd.errors import DataError
from hgd.npz import pack, unpack
from hgd.world.geometry import ACT_DIM, OBS_DIM

SCHEMA_VERSION = 2  # 2: the columns cause, ideal_action, safety, terminated and truncated (issue 22)


def column(dtype: type, shape: tuple[int, ...], doc: str, fill: Any = None) -> Any:
    """A Records field: its dtype, the shape of one row, and what it holds. A column with a `fill`
    value may be left out when Records are built (every row then holds `fill`)."""
    metadata = {"dtype": np.dtype(dtype), "shape": shape, "doc": doc, "fill": fill}
    return field(metadata=metadata) if fill is None else field(default=None, metadata=metadata)


@dataclass(frozen=True)
class Records:
    obs: np.ndarray = column(np.float32, (OBS_DIM,), "the novice's observation o_t")
    expert_action: np.ndarray = column(np.float32, (ACT_DIM,), "the expert's (simulated or real person's) command: the label")
    novice_action: np.ndarray = column(np.float32, (ACT_DIM,), "the novice's command (NaN when no novice was driving)")
    executed_action: np.ndarray = column(np.float32, (ACT_DIM,), "what the car executed (after the env's clip)")
    expert_in_control: np.ndarray = column(bool, (), "the expert's action was executed")
    labelled: np.ndarray = column(bool, (), "(obs, expert_action) belongs to D")
    takeover: np.ndarray = column(bool, (), "the expert took control at this step")
    doubt: np.ndarray = column(np.float32, (), "the novice's doubt d_N(o_t) (NaN without a novice)")
    state: np.ndarray = column(np.float64, (4,), "the full state x_t = (x, y, theta, speed)")
    collision_start: np.ndarray = column(bool, (), "a collision began in the step taken from x_t")
    departure_start: np.ndarray = column(bool, (), "a road departure began in that step")
    off_road: np.ndarray = column(bool, (), "off the road at the end of that step")
    distance: np.ndarray = column(np.float32, (), "metres driven in that step")
    epoch: np.ndarray = column(np.int32, (), "0 for the BC seed data, i for epoch i")
    rollout: np.ndarray = column(np.int32, (), "rollout index within its collection")
    seed: np.ndarray = column(np.int64, (), "the road's seed")
    # optional on construction (the test drives leave them out): each row holds the fill value then
    cause: np.ndarray = column(np.uint8, (), "why the expert took control at this step: a bit mask over "
                               "hgd.algorithms.gates.CAUSES (0 where no takeover)", fill=0)
    ideal_action: np.ndarray = column(np.float32, (ACT_DIM,), "the ideal expert's command at x_t (pi_H without a "
                                      "person's delay, noise, wheel lag, over-correction or plan spread; NaN "
                                      "without a simulated expert)", fill=np.nan)
    safety: np.ndarray = column(np.float32, (), "the gate's learned Q_R(o_t, pi_N(o_t)), the discounted "
                                "probability of success for the novice's action (ThriftyDAgger; NaN elsewhere)",
                                fill=np.nan)
    terminated: np.ndarray = column(bool, (), "the env ended the episode after this step (end of road, off road, "
                                    "or a collision or departure it terminates on)", fill=False)
    truncated: np.ndarray = column(bool, (), "the env's time limit ended the episode after this step", fill=False)

    def __post_init__(self) -> None:
        rows = np.asarray(self.obs).shape[0] if np.asarray(self.obs).ndim else 0
        for name, (dtype, shape) in COLUMNS.items():
            if getattr(self, name) is None:  # an optional column left out: every row holds its fill value
                object.__setattr__(self, name, np.full((rows, *shape), FILLS[name], dtype))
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
        unfit = rows._unfit_labels()
        if unfit:
            raise DataError(unfit)
        return rows.obs, rows.expert_action

    def _unfit_labels(self) -> str | None:
        """What makes the labelled rows unfit to train on (a non-finite observation or label), or None."""
        for name in ("obs", "expert_action"):
            bad = ~np.isfinite(getattr(self, name)[self.labelled]).all(axis=1)
            if bad.any():
                return f"dataset column {name!r} has non-finite values (first at labelled row {int(np.argmax(bad))})"
        return None

    def rollout_starts(self) -> np.ndarray:
        """Row indices where a rollout starts (its epoch, rollout index or road seed changes), and len(self) last."""
        n = len(self)
        if n == 0:
            return np.array([0])
        change = (np.diff(self.epoch) != 0) | (np.diff(self.rollout) != 0) | (np.diff(self.seed) != 0)
        return np.concatenate(([0], np.flatnonzero(change) + 1, [n]))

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
        return pack({"schema_version": SCHEMA_VERSION, "rows": len(self)}, arrays)

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "records") -> Records:
        """Parse `to_bytes` output; `source` (e.g. a file name) goes into error messages, which also
        refuse a non-finite observation or label of a labelled row."""
        header, arrays = unpack(data, source, "hgd records file", part="column")
        version = header.get("schema_version")
        if version != SCHEMA_VERSION:
            raise DataError(f"{source}: records schema version {version!r}, this hgd reads {SCHEMA_VERSION}")
        missing = sorted(set(COLUMNS) - set(arrays))
        if missing:
            raise DataError(f"{source}: records lack column(s) {', '.join(missing)}")
        wrong = [f"{name} is {arrays[name].dtype}, not {np.dtype(dtype)}" for name, (dtype, _) in COLUMNS.items()
                 if arrays[name].dtype != np.dtype(dtype)]
        if wrong:  # a file to_bytes wrote has each column's own dtype: another one is not cast silently
            raise DataError(f"{source}: records column type(s): {'; '.join(wrong)}")
        try:
            records = cls(**{name: arrays[name] for name in COLUMNS})
        except DataError as exc:  # a column's shape or row count: named with the file
            raise DataError(f"{source}: {exc}") from None
        if len(records) != header.get("rows"):
            raise DataError(f"{source}: header says {header.get('rows')} rows, found {len(records)}")
        unfit = records._unfit_labels()
        if unfit:
            raise DataError(f"{source}: {unfit}")
        return records


COLUMNS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {f.name: (f.metadata["dtype"], f.metadata["shape"])
                                                         for f in fields(Records)}
FILLS: dict[str, Any] = {f.name: f.metadata["fill"] for f in fields(Records) if f.metadata["fill"] is not None}


class RecordsBuilder:
    """Rows appended one step at a time (every column of COLUMNS, by name), Records at the end:
    collect's buffer."""

    def __init__(self) -> None:
        self._columns: dict[str, list] = {name: [] for name in COLUMNS}

    def __len__(self) -> int:
        return len(self._columns["obs"])

    def append(self, **row: Any) -> None:
        if row.keys() != self._columns.keys():
            raise DataError(f"a records row needs exactly the columns {', '.join(COLUMNS)}; got {', '.join(row)}")
        for name, value in row.items():
            self._columns[name].append(value)

    def truncate(self, rows: int) -> None:
        """Drop every row from `rows` on (a rollout that did not complete)."""
        for values in self._columns.values():
            del values[rows:]

    def labels(self) -> int:
        return int(sum(self._columns["labelled"]))

    def records(self, start: int = 0, stop: int | None = None) -> Records:
        stop = len(self) if stop is None else stop
        if stop <= start:
            return Records.empty()
        return Records(**{name: np.asarray(values[start:stop]) for name, values in self._columns.items()})
