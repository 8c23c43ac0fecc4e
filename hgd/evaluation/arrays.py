"""The input checks of the evaluation's measures: a finite float array or a boolean one, or a DataError
naming the argument."""

from __future__ import annotations

from typing import Any

import numpy as np

from hgd.errors import DataError

__all__ = ["bool_array", "float_array"]


def float_array(name: str, x: Any, *, ndim: int | None = None, allow_empty: bool = False) -> np.ndarray:
    """``x`` as a finite float64 array, or DataError naming ``name``."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name}: cannot be read as a float array ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise DataError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if not allow_empty and arr.size == 0:
        raise DataError(f"{name}: empty array")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name}: contains NaN or infinite values")
    return arr


def bool_array(name: str, x: Any, *, ndim: int | None = None) -> np.ndarray:
    """``x`` as a bool array; accepts bool dtype or numbers that are all 0 or 1."""
    arr = np.asarray(x)
    if ndim is not None and arr.ndim != ndim:
        raise DataError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if arr.size == 0:
        raise DataError(f"{name}: empty array")
    if arr.dtype == np.bool_:
        return arr
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise DataError(f"{name}: expected a boolean array, got dtype {arr.dtype}")
    # Silently thresholding e.g. 0.7 or NaN would hide an upstream bug.
    if not np.all((arr == 0) | (arr == 1)):
        raise DataError(f"{name}: expected booleans (or 0/1 values only)")
    return arr.astype(bool)
