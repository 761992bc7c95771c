"""The official scorer: one implementation that every table, leaderboard entry and test uses."""

from ..predictions import PredictionsError, check_predictions
from .framewise import (
    MACRO_ALL_CLASSES,
    MACRO_SUPPORTED_CLASSES,
    ScoringError,
    check_scores,
    classification_report,
    confusion_matrix,
    resolve_top_k,
    top1,
)
from .report import (
    OVERLAPS,
    Report,
    plot_confusion,
    plot_timeline,
    recording_scores,
    score,
    table_ii,
)
from .segmental import CONVENTIONS, edit_score, segment_counts, segmental_f1, segments

__all__ = [
    "CONVENTIONS",
    "MACRO_ALL_CLASSES",
    "MACRO_SUPPORTED_CLASSES",
    "OVERLAPS",
    "PredictionsError",
    "Report",
    "check_predictions",
    "plot_confusion",
    "plot_timeline",
    "recording_scores",
    "score",
    "table_ii",
    "ScoringError",
    "check_scores",
    "classification_report",
    "confusion_matrix",
    "edit_score",
    "resolve_top_k",
    "segment_counts",
    "segmental_f1",
    "segments",
    "top1",
]
