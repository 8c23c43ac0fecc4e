"""The novice's checkpoint bytes: safetensors tensors plus JSON metadata, checked on load.

encode() writes what Ensemble.to_bytes returns; decode() reads it back into the arrays
and config Ensemble.from_bytes builds an ensemble from. Only JSON and raw float32 arrays
are read, never code.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import safetensors
import safetensors.numpy

from hgd.errors import CheckpointError, ConfigError
from hgd.novice.config import EnsembleConfig

CHECKPOINT_FORMAT = 1
"""Version of the bytes written by `Ensemble.to_bytes`; bumped on any incompatible change."""

_METADATA_KEY = "hgd.novice.ensemble"  # the safetensors metadata key (part of the format: never rename)
NORMALISATION = ("obs_mean", "obs_std", "act_mean", "act_std")


class Decoded(NamedTuple):
    """What a checkpoint holds: the Ensemble constructor's arguments and the dims its metadata states."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    normalisation: dict[str, np.ndarray]
    config: EnsembleConfig
    obs_dim: int
    act_dim: int


def encode(
    weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], normalisation: Mapping[str, np.ndarray],
    config: EnsembleConfig, obs_dim: int, act_dim: int,
) -> bytes:
    """A safetensors checkpoint: tensors layers.{l}.weight (M, in, out) and
    layers.{l}.bias (M, out), float32; metadata JSON with format version, a
    sha256 of the tensors, obs_dim, act_dim, the config and the normalisation."""
    tensors: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(zip(weights, biases)):
        tensors[f"layers.{i}.weight"] = np.ascontiguousarray(w)
        tensors[f"layers.{i}.bias"] = np.ascontiguousarray(b)
    meta = {
        "format": CHECKPOINT_FORMAT,
        "tensors_sha256": _digest(tensors),
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "config": config.to_dict(),
        # float32 -> Python float -> JSON is exact, so the round trip is bit-identical.
        "normalisation": {k: [float(v) for v in a] for k, a in normalisation.items()},
    }
    return safetensors.numpy.save(tensors, metadata={_METADATA_KEY: json.dumps(meta)})


def decode(data: bytes, expected_obs_dim: int | None = None) -> Decoded:
    """The arrays and config of bytes written by `encode`. Raises CheckpointError for corrupt
    or truncated bytes (the tensors are checked against their sha256), a different format
    version, missing or mis-shaped tensors, or an obs_dim other than expected_obs_dim."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise CheckpointError(f"checkpoint must be bytes, got {type(data).__name__}")
    data = bytes(data)
    meta = _read_metadata(data)
    version = meta.get("format")
    if version != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint format version is {version!r}; this code reads {CHECKPOINT_FORMAT}")
    try:
        obs_dim = int(meta["obs_dim"])
        act_dim = int(meta["act_dim"])
        raw_config = dict(meta["config"])
        norm = {k: np.asarray(meta["normalisation"][k], dtype=np.float32) for k in NORMALISATION}
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint metadata is incomplete or malformed: {exc!r}") from None
    if expected_obs_dim is not None and obs_dim != expected_obs_dim:
        raise CheckpointError(f"checkpoint has obs_dim={obs_dim}, expected {expected_obs_dim}")
    try:
        config = EnsembleConfig(**raw_config)
    except (TypeError, ConfigError) as exc:
        raise CheckpointError(f"checkpoint config is invalid: {exc}") from None
    try:
        tensors = safetensors.numpy.load(data)
    except (safetensors.SafetensorError, ValueError, TypeError, OverflowError) as exc:
        raise CheckpointError(f"checkpoint tensors are corrupt or truncated: {exc}") from None

    if meta.get("tensors_sha256") != _digest(tensors):
        raise CheckpointError("checkpoint tensors are corrupt: their sha256 does not match the metadata")
    n_layers = len(config.hidden) + 1
    expected = {f"layers.{i}.{part}" for i in range(n_layers) for part in ("weight", "bias")}
    missing, extra = sorted(expected - tensors.keys()), sorted(tensors.keys() - expected)
    if missing or extra:
        raise CheckpointError(f"checkpoint tensors do not match config: missing {missing}, unexpected {extra}")
    for name, tensor in tensors.items():
        if tensor.dtype != np.float32:
            raise CheckpointError(f"checkpoint tensor {name} has dtype {tensor.dtype}, expected float32")
    weights = [tensors[f"layers.{i}.weight"] for i in range(n_layers)]
    biases = [tensors[f"layers.{i}.bias"] for i in range(n_layers)]
    return Decoded(weights, biases, norm, config, obs_dim, act_dim)


def _digest(tensors: dict[str, np.ndarray]) -> str:
    """sha256 over names, dtypes, shapes and bytes: safetensors has no checksum, and a
    flipped bit in a weight would otherwise load silently."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = np.ascontiguousarray(tensors[name])
        h.update(f"{name}|{t.dtype.str}|{t.shape}|".encode())
        h.update(t.tobytes())
    return h.hexdigest()


def _read_metadata(data: bytes) -> dict:
    """The hgd metadata dict from a safetensors header (8-byte little-endian header
    length, then a JSON header), parsed by hand because safetensors' in-memory
    loaders do not return metadata."""
    if len(data) < 8:
        raise CheckpointError(f"checkpoint is truncated: {len(data)} bytes, not even a header")
    header_len = int.from_bytes(data[:8], "little")
    if header_len > len(data) - 8:
        raise CheckpointError(
            f"checkpoint is truncated or corrupt: header claims {header_len} bytes, {len(data) - 8} present"
        )
    try:
        header = json.loads(data[8 : 8 + header_len])
        meta = json.loads(header["__metadata__"][_METADATA_KEY])
    except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"checkpoint header is corrupt or not an hgd novice checkpoint: {exc!r}") from None
    if not isinstance(meta, dict):
        raise CheckpointError("checkpoint metadata is not a JSON object")
    return meta
