"""Evaluation of novices: Bhattacharyya distance, risk-map classification, event rates, aggregation,
test drives (learning curves, Table II), safety inside/outside P-hat (Table I), risk maps and the
paper's figures (hgd.evaluation.plots, imported on demand: it needs matplotlib)."""

from __future__ import annotations

import importlib
from typing import Any

# name -> module: loaded on first use, so `import hgd.evaluation.config` (every pipeline stage does) does
# not pay for scipy and the risk maps
_EXPORTS = {
    "EvalConfig": "config",
    "EventSummary": "metrics",
    "OPTIMISED": "riskmap",
    "RiskMap": "riskmap",
    "SCORE_NAMES": "metrics",
    "SafetyGroup": "safety",
    "SafetySample": "safety",
    "bhattacharyya_coefficient": "metrics",
    "bhattacharyya_distance": "metrics",
    "check_start_set": "starts",
    "classification_scores": "metrics",
    "classification_sweep": "riskmap",
    "curve_episodes": "episodes",
    "drive_episodes": "driving",
    "drive_together": "driving",
    "driving_performance": "driving",
    "empty_summary": "driving",
    "event_summary": "metrics",
    "events": "driving",
    "fan_curvatures": "riskmap",
    "fan_states": "riskmap",
    "final_episodes": "episodes",
    "fixed_episodes": "episodes",
    "fixed_layouts": "episodes",
    "in_s": "starts",
    "lane_start": "episodes",
    "learning_curve_point": "driving",
    "map_poses": "riskmap",
    "mean_and_se": "metrics",
    "nested_bootstrap": "stats",
    "occupancy": "riskmap",
    "on_lane_line": "driving",
    "optimum": "metrics",
    "per_start": "driving",
    "per_start_steering": "driving",
    "pixel_grid": "riskmap",
    "random_ego_pose": "riskmap",
    "random_start": "starts",
    "ratio": "safety",
    "risk_map": "riskmap",
    "road": "episodes",
    "safety_evaluation": "safety",
    "sample_initialisations": "safety",
    "split_drives": "driving",
    "start_episodes": "episodes",
    "steering_samples": "driving",
    "summarise": "driving",
    "threshold_grid": "riskmap",
    "threshold_sweep": "metrics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"hgd.evaluation.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'hgd.evaluation' has no attribute {name!r}")
