"""Which code and settings produced a result: the repository's commit and the config's hash
(results.json, the MLflow runs)."""

from __future__ import annotations

import hashlib
import subprocess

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


def config_sha256(cfg: DictConfig) -> str:
    """sha256 of the resolved config's YAML without its `tracking` group: the same settings give the
    same hash whatever MLflow store they are logged to."""
    science = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k not in NOT_SCIENCE}
    return hashlib.sha256(OmegaConf.to_yaml(OmegaConf.create(science)).encode()).hexdigest()
