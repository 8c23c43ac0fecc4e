"""BC, DAgger and HG-DAgger: the gates, the rollout loop, records, beta schedules and tau."""

from hgd.algorithms.gates import METHODS, CoinFlipGate, Decision, ExpertOnlyGate, HumanGatedGate
from hgd.algorithms.records import COLUMNS, SCHEMA_VERSION, Records
from hgd.algorithms.rollout import collect, derive_seed
from hgd.algorithms.schedules import ConstantSchedule, ExponentialSchedule, LinearSchedule, make_schedule
from hgd.algorithms.threshold import ThresholdFit, fit_threshold

__all__ = [
    "COLUMNS", "METHODS", "SCHEMA_VERSION", "CoinFlipGate", "ConstantSchedule", "Decision", "ExpertOnlyGate",
    "ExponentialSchedule", "HumanGatedGate", "LinearSchedule", "Records", "ThresholdFit", "collect",
    "derive_seed", "fit_threshold", "make_schedule",
]
