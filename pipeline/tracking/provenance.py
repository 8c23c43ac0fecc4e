"""Which code and settings produced a result: the repository's commit, the hgd library's sources and the
config's hash (results.json, study.json, the MLflow runs)."""

from __future__ import annotations

import hashlib
import subprocess
from functools import cache

from omegaconf import DictConfig, OmegaConf

from pipeline.base.config import ROOT

NOT_SCIENCE = ("tracking",)  # where the results are logged, not what produced them


def git_commit() -> str:
    """HEAD of the repository the pipeline runs from, or "unknown" outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


@cache
def science_sha256() -> str:
    """sha256 of the hgd library's Python sources (each hgd/**/*.py file's path and bytes, in path order):
    the library a result was computed by. Two commits that differ only in the pipeline's code, the config,
    the docs, the outputs or hgd's data files (its paper_results.json) give the same hash. Cached per
    process; `science_sha256.__wrapped__()` reads the files again (a study unit checks that they did not
    change while it ran)."""
    digest = hashlib.sha256()
    for path in sorted((ROOT / "hgd").rglob("*.py")):
        digest.update(path.relative_to(ROOT).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def config_sha256(cfg: DictConfig) -> str:
    """sha256 of the resolved config's YAML without its `tracking` group: the same settings give the
    same hash whatever MLflow store they are logged to."""
    science = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k not in NOT_SCIENCE}
    return hashlib.sha256(OmegaConf.to_yaml(OmegaConf.create(science)).encode()).hexdigest()
