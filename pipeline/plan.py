"""The pipeline's plan: which stages run, in which order, on which artifacts.

One description serves the DVC DAG (params.yaml's `chain`, read by dvc.yaml's `foreach`)
and the in-process runs (a sweep job, a person's epochs): epoch i of method M is the
stages rollout, aggregate and train, reading N_i and D after epoch i-1 (for i = 1 the
shared N_1 and D_BC), each stage over every training seed, each output one folder.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.artifacts import Layout

EPOCH_STAGES = ("rollout", "aggregate", "train")  # one epoch of Algorithm 1


def epochs_of(epochs: int, methods: tuple[str, ...]) -> list[tuple[str, int]]:
    """(method, epoch) in DAG order."""
    return [(m, i) for m in methods for i in range(1, epochs + 1)]


def chain(epochs: int, methods: tuple[str, ...]) -> dict[str, dict]:
    """params.yaml's chain: per (method, epoch) of `methods` its stage arguments and folders."""
    layout = Layout(Path("outputs"))
    return {
        f"{m}-{i}": {
            "method": m,
            "epoch": i,
            "novice_in": str(layout.novices_dir(m, i - 1)),
            "dataset_in": str(layout.datasets_dir(m, i - 1)),
            "rollout": str(layout.rollouts_dir(m, i)),
            "dataset": str(layout.datasets_dir(m, i)),
            "novice": str(layout.novices_dir(m, i)),
        }
        for m, i in epochs_of(epochs, methods)
    }
