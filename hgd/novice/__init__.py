"""The novice policy: a stacked-weight MLP ensemble whose member disagreement is its doubt."""

from hgd.novice.ensemble import (
    ACTIVATIONS,
    CHECKPOINT_FORMAT,
    STD_FLOOR,
    Ensemble,
    EnsembleConfig,
    TrainingReport,
)

__all__ = [
    "ACTIVATIONS",
    "CHECKPOINT_FORMAT",
    "STD_FLOOR",
    "Ensemble",
    "EnsembleConfig",
    "TrainingReport",
]
