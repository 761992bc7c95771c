"""Segmental metrics of later work on this dataset: F1@k (IoU overlap k) and the edit score.

Two incompatible F1@k conventions are in use, and a number means nothing without its name:

- ``"per-sequence"`` (the ASSIGN code): F1@k of each (recording, hand) sequence, then the mean over sequences;
  every class counts, *idle* included.
- ``"pooled"`` (the MS-TCN evaluation code): true positives, false positives and false negatives summed over all
  sequences, then one F1; segments of a background class (*idle* by default) are excluded.

Segments are maximal runs of one label. A predicted segment is a true positive if the same-class true segment with
which it has the highest IoU reaches the overlap and was not matched before (MS-TCN's greedy rule); otherwise it is a
false positive; unmatched true segments are false negatives. Frames whose true label is ``-1`` (unlabelled) are
removed from both sequences before segmenting, as the framewise protocol skips them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .framewise import NUM_ACTIONS, ScoringError

CONVENTIONS: tuple[str, ...] = ("per-sequence", "pooled")
IDLE = 0


def segments(labels: np.ndarray, *, background: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of equal labels as ``(label, start, end)`` arrays (end exclusive), background runs dropped."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.r_[0, change]
    ends = np.r_[change, len(labels)]
    seg_labels = labels[starts]
    if background is not None:
        keep = seg_labels != background
        seg_labels, starts, ends = seg_labels[keep], starts[keep], ends[keep]
    return seg_labels.astype(np.int64), starts.astype(np.int64), ends.astype(np.int64)


def _pairs(true_seqs: Sequence[np.ndarray], pred_seqs: Sequence[np.ndarray]):
    if len(true_seqs) != len(pred_seqs):
        raise ScoringError(f"got {len(true_seqs)} true sequences but {len(pred_seqs)} predicted ones")
    for k, (t, p) in enumerate(zip(true_seqs, pred_seqs)):
        t, p = np.asarray(t), np.asarray(p)
        if t.shape != p.shape or t.ndim != 1:
            raise ScoringError(f"sequence {k}: true labels {t.shape} and predictions {p.shape} must be equal 1-D")
        if np.any((p < 0) | (p >= NUM_ACTIONS)):
            raise ScoringError(f"sequence {k}: predicted action ids must be in 0..{NUM_ACTIONS - 1}")
        if np.any((t < -1) | (t >= NUM_ACTIONS)):
            raise ScoringError(f"sequence {k}: true labels must be -1 or an action id 0..{NUM_ACTIONS - 1}")
        keep = t >= 0
        yield t[keep], p[keep]


def segment_counts(y_true: np.ndarray, y_pred: np.ndarray, overlap: float, *, background: int | None = None):
    """``(tp, fp, fn)`` of predicted segments against true segments at IoU ``overlap`` for one sequence."""
    p_label, p_start, p_end = segments(y_pred, background=background)
    t_label, t_start, t_end = segments(y_true, background=background)
    if len(p_label) == 0 or len(t_label) == 0:
        return 0, len(p_label), len(t_label)
    inter = np.minimum(p_end[:, None], t_end[None, :]) - np.maximum(p_start[:, None], t_start[None, :])
    union = np.maximum(p_end[:, None], t_end[None, :]) - np.minimum(p_start[:, None], t_start[None, :])
    iou = np.clip(inter, 0, None) / union * (p_label[:, None] == t_label[None, :])
    # MS-TCN's greedy pass in time order: a prediction is a true positive iff its best-IoU true segment reaches the
    # overlap and no earlier prediction took it. So the true positives are the distinct best segments that reach it.
    best = np.argmax(iou, axis=1)
    reach = iou[np.arange(len(p_label)), best] >= overlap
    tp = len(np.unique(best[reach]))
    return tp, len(p_label) - tp, len(t_label) - tp


def _f1(tp: float, fp: float, fn: float) -> float:
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    return 2 * precision * recall / (precision + recall) if precision + recall else 0.0


def segmental_f1(
    true_seqs: Sequence[np.ndarray],
    pred_seqs: Sequence[np.ndarray],
    *,
    overlap: float,
    convention: str,
    background: int | None = IDLE,
) -> float:
    """Segmental F1@overlap, a fraction in [0, 1], under the named convention.

    ``background`` applies to the ``"pooled"`` convention only (default *idle*; ``None`` keeps every class); the
    ``"per-sequence"`` convention always counts every class.

    Examples
    --------
    >>> segmental_f1([[0, 0, 1, 1]], [[0, 0, 1, 1]], overlap=0.5, convention="per-sequence")
    1.0
    """
    if convention not in CONVENTIONS:
        raise ScoringError(f"unknown convention {convention!r}; expected one of {list(CONVENTIONS)}")
    if not 0 < overlap <= 1:
        raise ScoringError(f"overlap must be in (0, 1], got {overlap}")
    if convention == "per-sequence":
        scores = [_f1(*segment_counts(t, p, overlap)) for t, p in _pairs(true_seqs, pred_seqs)]
        return float(np.mean(scores)) if scores else 0.0
    totals = np.zeros(3)
    for t, p in _pairs(true_seqs, pred_seqs):
        totals += segment_counts(t, p, overlap, background=background)
    return _f1(*totals)


def _levenshtein(a: np.ndarray, b: np.ndarray) -> int:
    if len(a) > len(b):  # loop over the shorter sequence, vectorise over the longer
        a, b = b, a
    row = np.arange(len(b) + 1)
    for i in range(1, len(a) + 1):
        prev, row = row, np.empty_like(row)
        row[0] = i
        cost = (b != a[i - 1]).astype(np.int64)
        # row[j] = min(prev[j] + 1, prev[j-1] + cost, row[j-1] + 1): the last term needs a running minimum.
        diag = np.minimum(prev[1:] + 1, prev[:-1] + cost)
        row[1:] = diag
        row = np.minimum.accumulate(row - np.arange(len(row))) + np.arange(len(row))
    return int(row[-1])


def edit_score(
    true_seqs: Sequence[np.ndarray], pred_seqs: Sequence[np.ndarray], *, background: int | None = None
) -> float:
    """Segmental edit score in [0, 1]: 1 − normalised Levenshtein distance of segment label sequences, averaged.

    As in the MS-TCN evaluation code: per sequence ``1 - D / max(len(pred segments), len(true segments))``, then
    the mean over sequences; ``background`` segments (none by default) are dropped first.
    """
    scores = []
    for t, p in _pairs(true_seqs, pred_seqs):
        a = segments(p, background=background)[0]
        b = segments(t, background=background)[0]
        longest = max(len(a), len(b))
        scores.append(1.0 - _levenshtein(a, b) / longest if longest else 1.0)
    return float(np.mean(scores)) if scores else 0.0
