"""Atomic writing: every artifact goes to a temporary file in its folder and is renamed into place,
so a killed stage leaves either the previous artifact or the new one, never half of one; rerunning
the stage completes it.

Inside `staged()` (every stage's seeds run there, pipeline.runner) a write stops short of the
rename: its temporary file is kept back, and `commit` renames every seed's files into place once
all of them succeeded (`discard` removes them where one failed), so a failed stage changes no
artifact. `remove_stale` removes the temporary files a killed run left beside an artifact."""

from __future__ import annotations

import contextlib
import glob
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hgd.errors import StorageError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp's files are owner-only


_staging: list[tuple[str, str]] | None = None  # (temporary file, artifact) pairs held back by staged()


@contextlib.contextmanager
def staged() -> Iterator[list[tuple[str, str]]]:
    """Hold back every write inside as a (temporary file, artifact) pair in the list yielded;
    an exception inside removes them (and propagates)."""
    global _staging
    outer, _staging = _staging, []
    pairs = _staging
    try:
        yield pairs
    except BaseException:
        discard(pairs)
        raise
    finally:
        _staging = outer


def commit(pairs: list[tuple[str, str]]) -> None:
    """Rename staged files into place, then remove what killed runs left beside them."""
    for tmp, path in pairs:
        try:
            os.replace(tmp, path)
        except OSError as exc:
            raise StorageError(f"cannot write {path}: {exc.strerror or exc}") from None
    for path in dict.fromkeys(Path(p) for _, p in pairs):
        remove_stale(path)


def discard(pairs: list[tuple[str, str]]) -> None:
    for tmp, _ in pairs:
        with contextlib.suppress(OSError):
            Path(tmp).unlink(missing_ok=True)


def remove_stale(path: Path) -> None:
    """Remove the temporary files of `path` (`.NAME.*.tmp`) that an earlier, killed write left."""
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_bytes(path: Path, data: bytes, *, now: bool = False) -> None:
    """Write `data` to a temporary file beside `path` and rename it into place: `path` holds the
    old bytes or the new ones, never half. Inside `staged()` the rename waits for `commit` (unless
    `now`: a write that must survive a later failure, such as a person's completed rollouts).
    What the operating system refuses (no permission, a full disk, a file where the folder should
    be) is a StorageError naming `path`."""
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
        if _staging is not None and not now:
            for held in [pair for pair in _staging if pair[1] == str(path)]:  # a rewrite replaces the held file
                _staging.remove(held)
                discard([held])
            _staging.append((tmp, str(path)))
            return
        os.replace(tmp, path)
        remove_stale(path)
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
