"""Arrays with a JSON header in one .npz, every array under its own SHA-256: the format of hgd's
records files and critic checkpoints. Read without pickle, so no code runs on load; a truncated,
corrupted or foreign file is refused naming its source."""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from typing import Any

import numpy as np

from hgd.errors import DataError, HgdError

HEADER = "__header__"


def digest(array: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()


def pack(header: dict[str, Any], arrays: dict[str, np.ndarray], *, sort_keys: bool = False) -> bytes:
    """The .npz of `arrays` with `header` plus a "sha256" entry: each array's digest."""
    text = json.dumps({**header, "sha256": {name: digest(a) for name, a in arrays.items()}}, sort_keys=sort_keys)
    buffer = io.BytesIO()
    np.savez(buffer, **{HEADER: np.frombuffer(text.encode(), np.uint8)}, **arrays)
    return buffer.getvalue()


def unpack(data: bytes, source: str, what: str, error: type[HgdError] = DataError,
           part: str = "array") -> tuple[dict, dict[str, np.ndarray]]:
    """(header, arrays) of a `pack`ed file, each array checked against its digest; `error` naming
    `source` for a file that is not one (`what` names the kind of file, e.g. "hgd records file", and
    `part` what its arrays are to a reader, e.g. "column")."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            header = json.loads(bytes(npz[HEADER]).decode())
            arrays = {name: npz[name] for name in npz.files if name != HEADER}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, UnicodeDecodeError,
            json.JSONDecodeError) as exc:
        raise error(f"{source}: not a readable {what} ({exc})") from None
    if not isinstance(header, dict) or not isinstance(header.get("sha256"), dict):
        raise error(f"{source}: the {what}'s header is malformed (not written by hgd?)")
    for name, array in arrays.items():
        if digest(array) != header["sha256"].get(name):
            raise error(f"{source}: {part} {name!r} fails its checksum (corrupted or truncated file)")
    return header, arrays
