"""Evaluation of novices: Bhattacharyya distance, risk-map classification, event rates, aggregation."""

from hgd.evaluation.metrics import (
    SCORE_NAMES,
    EventSummary,
    best_threshold,
    bhattacharyya_coefficient,
    bhattacharyya_distance,
    classification_scores,
    confidence_interval,
    confusion,
    discrete_bhattacharyya_coefficient,
    discrete_bhattacharyya_distance,
    event_summary,
    mean_and_se,
    pool_summaries,
    threshold_sweep,
)

__all__ = [
    "SCORE_NAMES",
    "EventSummary",
    "best_threshold",
    "bhattacharyya_coefficient",
    "bhattacharyya_distance",
    "classification_scores",
    "confidence_interval",
    "confusion",
    "discrete_bhattacharyya_coefficient",
    "discrete_bhattacharyya_distance",
    "event_summary",
    "mean_and_se",
    "pool_summaries",
    "threshold_sweep",
]
