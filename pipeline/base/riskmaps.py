"""The risk maps' file format (stage risk writes it, the report reads it)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from hgd.world.config import WorldConfig
from hgd.world.layout import Layout as WorldLayout
from pipeline.base.readers import MadeBy, read_npz


def risk_map_to_bytes(risk) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, xs=risk.xs, ys=risk.ys, doubt=risk.doubt, occupied=risk.occupied,
                        obstacles=risk.layout.as_array(), ego_pose=np.asarray(risk.ego_pose, dtype=np.float64),
                        samples=risk.samples, sample_doubts=risk.sample_doubts, resolution=np.array(risk.resolution),
                        **({} if risk.interpolated is None else {"interpolated": risk.interpolated}))
    return buffer.getvalue()


def read_risk_map(path: Path, world: WorldConfig, made_by: MadeBy):
    from hgd.evaluation.riskmap import RiskMap

    def build(npz):
        return RiskMap(xs=npz["xs"], ys=npz["ys"], doubt=npz["doubt"], occupied=npz["occupied"],
                       layout=WorldLayout(npz["obstacles"], world), ego_pose=tuple(float(v) for v in npz["ego_pose"]),
                       samples=npz["samples"], sample_doubts=npz["sample_doubts"], resolution=float(npz["resolution"]),
                       interpolated=npz["interpolated"] if "interpolated" in npz.files else None)

    return read_npz(path, made_by, build)
