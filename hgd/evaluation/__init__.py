"""Evaluation of novices: Bhattacharyya distance, risk-map classification, event rates, aggregation,
test drives (learning curves, Table II), safety inside/outside P-hat (Table I), risk maps and the
paper's figures (hgd.evaluation.plots, imported on demand: it needs matplotlib)."""

from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import (
    curve_episodes,
    drive_episodes,
    driving_performance,
    empty_summary,
    events,
    final_episodes,
    fixed_episodes,
    fixed_layouts,
    lane_start,
    learning_curve_point,
    random_start,
    road,
    split_drives,
    steering_samples,
    summarise,
)
from hgd.evaluation.metrics import (
    SCORE_NAMES,
    EventSummary,
    bhattacharyya_coefficient,
    bhattacharyya_distance,
    classification_scores,
    event_summary,
    mean_and_se,
    optimum,
    threshold_sweep,
)
from hgd.evaluation.riskmap import (
    OPTIMISED,
    RiskMap,
    classification_sweep,
    fan_curvatures,
    fan_states,
    map_poses,
    occupancy,
    pixel_grid,
    random_ego_pose,
    risk_map,
    threshold_grid,
)
from hgd.evaluation.safety import (
    SafetyGroup,
    SafetySample,
    in_s,
    ratio,
    safety_evaluation,
    sample_initialisations,
)

__all__ = [
    "OPTIMISED", "SCORE_NAMES", "EvalConfig", "EventSummary", "RiskMap", "SafetyGroup", "SafetySample",
    "bhattacharyya_coefficient", "bhattacharyya_distance", "classification_scores", "classification_sweep",
    "curve_episodes", "drive_episodes", "driving_performance", "empty_summary",
    "event_summary", "events", "fan_curvatures", "fan_states", "final_episodes", "fixed_episodes", "fixed_layouts",
    "in_s", "lane_start", "learning_curve_point", "map_poses", "mean_and_se", "occupancy", "optimum", "pixel_grid",
    "random_ego_pose", "random_start", "ratio", "risk_map", "road", "safety_evaluation", "sample_initialisations",
    "split_drives", "steering_samples", "summarise", "threshold_grid", "threshold_sweep",
]
