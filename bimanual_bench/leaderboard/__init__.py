"""Leaderboards: a submission format, its validation, re-scoring by the official scorer, rendered tables, verify.

The lessons of OGB's leaderboards: one official scorer (:func:`bimanual_bench.scoring.score`), versioned dataset ids
with content hashes, validation-only model selection, and predictions kept so that every entry can be re-scored.

From a classifier to an entry::

    result = evaluate(agent, "bimacs-sim-v2")
    make_submission(result, meta, "submission.npz")  # + submission.meta.json
    # bimanual-bench submit submission.npz --meta submission.meta.json
"""

from ..predictions import (
    FORMAT,
    CompactPredictions,
    SubmissionError,
    compact_from_scores,
    parse_compact,
    read_predictions,
    scores_from_top3,
    top3_from_scores,
)
from .entries import (
    DEFAULT_LEADERBOARD,
    ENTRY_FILES,
    HEADLINE,
    MAX_ENTRY_BYTES,
    Entry,
    Submission,
    check_entry_name,
    default_hardware,
    entry_name,
    load_entries,
    make_submission,
    prepare_entry,
    render_leaderboard,
    scores_document,
    submit,
)
from .meta import INPUTS, MetadataError, read_meta, validate_meta
from .render import RULES
from .verify import VerifyError, VerifyReport, verify

__all__ = [
    "DEFAULT_LEADERBOARD",
    "ENTRY_FILES",
    "FORMAT",
    "HEADLINE",
    "INPUTS",
    "MAX_ENTRY_BYTES",
    "RULES",
    "CompactPredictions",
    "Entry",
    "MetadataError",
    "Submission",
    "SubmissionError",
    "VerifyError",
    "VerifyReport",
    "check_entry_name",
    "compact_from_scores",
    "default_hardware",
    "entry_name",
    "load_entries",
    "make_submission",
    "parse_compact",
    "prepare_entry",
    "read_meta",
    "read_predictions",
    "render_leaderboard",
    "scores_document",
    "scores_from_top3",
    "submit",
    "top3_from_scores",
    "validate_meta",
    "verify",
]
