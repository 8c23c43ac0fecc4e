"""BC, DAgger, HG-DAgger and the robot-gated methods: the gates, the rollout loop, records, beta schedules and tau."""

from hgd.algorithms.gates import (
    CoinFlipGate,
    Decision,
    ExpertOnlyGate,
    HumanGatedGate,
    NoviceOnlyGate,
)
from hgd.algorithms.methods import ALL_METHODS, PAPER_METHODS, REGISTRY, display_name
from hgd.algorithms.records import COLUMNS, SCHEMA_VERSION, Records
from hgd.algorithms.rollout import Episode, collect, derive_seed
from hgd.algorithms.schedules import (
    ConstantSchedule,
    ExponentialSchedule,
    LinearSchedule,
    make_schedule,
)
from hgd.algorithms.threshold import ThresholdFit, fit_threshold

__all__ = [
    "ALL_METHODS", "COLUMNS", "PAPER_METHODS", "REGISTRY", "SCHEMA_VERSION", "CoinFlipGate", "ConstantSchedule",
    "Decision", "Episode", "ExpertOnlyGate", "ExponentialSchedule", "HumanGatedGate", "LinearSchedule",
    "NoviceOnlyGate", "Records", "ThresholdFit", "collect", "derive_seed", "display_name", "fit_threshold",
    "make_schedule",
]
