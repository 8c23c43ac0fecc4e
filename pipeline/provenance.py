"""Which code produced a result: the repository's commit (results.json, the study's MLflow runs)."""

from __future__ import annotations

import subprocess

from pipeline.config import ROOT


def git_commit() -> str:
    """HEAD of the repository the pipeline runs from, or "unknown" outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
