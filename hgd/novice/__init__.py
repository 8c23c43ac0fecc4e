"""The novice policy: a stacked-weight MLP ensemble whose member disagreement is its doubt.

  config      EnsembleConfig, TrainingReport and the checks of the input arrays
  ensemble    Ensemble: construction, numpy inference (act, doubt), fit, to/from bytes
  training    the torch training behind Ensemble.fit (imported only to train)
  checkpoint  the safetensors checkpoint format behind Ensemble.to_bytes / from_bytes
  selection   the rule that picked the optimiser's settings from a grid of converged fits (choose_setting)
"""

from hgd.novice.checkpoint import CHECKPOINT_FORMAT
from hgd.novice.config import ACTIVATIONS, STD_FLOOR, EnsembleConfig, TrainingReport
from hgd.novice.ensemble import Ensemble

__all__ = [
    "ACTIVATIONS",
    "CHECKPOINT_FORMAT",
    "STD_FLOOR",
    "Ensemble",
    "EnsembleConfig",
    "TrainingReport",
]
