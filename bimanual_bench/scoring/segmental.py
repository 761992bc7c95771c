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


def _concatenated(
    true_seqs: Sequence[np.ndarray], pred_seqs: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(true, pred, lengths)``: the sequences validated and concatenated (int64), unlabelled frames dropped, with
    each sequence's remaining length. The range checks run once over all sequences together (a scoring pass has
    thousands) and name the first sequence that fails."""
    if len(true_seqs) != len(pred_seqs):
        raise ScoringError(f"got {len(true_seqs)} true sequences but {len(pred_seqs)} predicted ones")
    ts, ps = [], []
    for k, (t, p) in enumerate(zip(true_seqs, pred_seqs)):
        t, p = np.asarray(t), np.asarray(p)
        if t.shape != p.shape or t.ndim != 1:
            raise ScoringError(f"sequence {k}: true labels {t.shape} and predictions {p.shape} must be equal 1-D")
        ts.append(t)
        ps.append(p)
    if not ts:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    lengths = np.array([len(t) for t in ts], dtype=np.int64)
    t_all, p_all = np.concatenate(ts), np.concatenate(ps)
    bad_p = (p_all < 0) | (p_all >= NUM_ACTIONS)
    bad_t = (t_all < -1) | (t_all >= NUM_ACTIONS)
    if bad_p.any() or bad_t.any():
        ends = np.cumsum(lengths)
        first_p = np.searchsorted(ends, np.argmax(bad_p), side="right") if bad_p.any() else len(ts)
        first_t = np.searchsorted(ends, np.argmax(bad_t), side="right") if bad_t.any() else len(ts)
        if first_p <= first_t:  # the first failing sequence, its predictions checked before its labels
            raise ScoringError(f"sequence {first_p}: predicted action ids must be in 0..{NUM_ACTIONS - 1}")
        raise ScoringError(f"sequence {first_t}: true labels must be -1 or an action id 0..{NUM_ACTIONS - 1}")
    keep = t_all >= 0
    kept_lengths = np.bincount(np.repeat(np.arange(len(ts)), lengths)[keep], minlength=len(ts))
    return t_all[keep].astype(np.int64), p_all[keep].astype(np.int64), kept_lengths.astype(np.int64)


class _Batch:
    """All (true, predicted) sequences, validated, unlabelled frames dropped, concatenated on one frame axis.

    Sequence ``s`` occupies frames ``starts[s]:starts[s + 1]``; a segment never crosses a sequence boundary, so
    segments of different sequences never overlap on the shared axis.
    """

    def __init__(self, true_seqs: Sequence[np.ndarray], pred_seqs: Sequence[np.ndarray]) -> None:
        self.true, self.pred, lengths = _concatenated(true_seqs, pred_seqs)
        self.num_sequences = len(lengths)
        self.starts = np.zeros(len(lengths) + 1, dtype=np.int64)
        np.cumsum(lengths, out=self.starts[1:])
        self._segments: dict[tuple[str, int | None], tuple[np.ndarray, ...]] = {}

    def segments(self, which: str, background: int | None) -> tuple[np.ndarray, ...]:
        """``(label, start, end, sequence)`` of every segment of ``"true"`` or ``"pred"``, in axis order."""
        key = (which, background)
        if key not in self._segments:
            labels = self.true if which == "true" else self.pred
            n = len(labels)
            cut = np.zeros(n + 1, dtype=bool)
            cut[1:n] = labels[1:] != labels[:-1]
            cut[self.starts] = True  # every sequence starts a segment (empty sequences add duplicate cuts at n)
            bounds = np.flatnonzero(cut)  # sorted and unique
            seg_start, seg_end = bounds[:-1], bounds[1:]
            seg_label = labels[seg_start]
            seg_seq = np.searchsorted(self.starts, seg_start, side="right") - 1
            if background is not None:
                keep = seg_label != background
                seg_label, seg_start, seg_end, seg_seq = seg_label[keep], seg_start[keep], seg_end[keep], seg_seq[keep]
            self._segments[key] = (seg_label, seg_start, seg_end, seg_seq)
        return self._segments[key]

    def counts(self, overlaps: Sequence[float], background: int | None) -> np.ndarray:
        """``(tp, fp, fn)`` per sequence and overlap, int64 ``[S, K, 3]`` (the same rule as :func:`segment_counts`)."""
        p_label, p_start, p_end, p_seq = self.segments("pred", background)
        t_label, t_start, t_end, t_seq = self.segments("true", background)
        s = self.num_sequences
        # candidate pairs: the true segments each prediction overlaps (same class only), found by binary search
        lo = np.searchsorted(t_end, p_start, side="right")
        hi = np.searchsorted(t_start, p_end, side="left")
        n_cand = hi - lo
        pair_pred = np.repeat(np.arange(len(p_label)), n_cand)
        pair_true = np.arange(len(pair_pred)) - np.repeat(np.cumsum(n_cand) - n_cand, n_cand) + lo[pair_pred]
        same = p_label[pair_pred] == t_label[pair_true]
        pair_pred, pair_true = pair_pred[same], pair_true[same]
        inter = np.minimum(p_end[pair_pred], t_end[pair_true]) - np.maximum(p_start[pair_pred], t_start[pair_true])
        union = np.maximum(p_end[pair_pred], t_end[pair_true]) - np.minimum(p_start[pair_pred], t_start[pair_true])
        iou = inter / union
        # each prediction's best true segment: highest IoU, ties to the earlier one (np.argmax's rule)
        order = np.lexsort((pair_true, -iou, pair_pred))
        first = np.ones(len(order), dtype=bool)
        first[1:] = pair_pred[order][1:] != pair_pred[order][:-1]
        best_true, best_iou = pair_true[order][first], iou[order][first]
        n_pred = np.bincount(p_seq, minlength=s)
        n_true = np.bincount(t_seq, minlength=s)
        out = np.zeros((s, len(overlaps), 3), dtype=np.int64)
        for k, overlap in enumerate(overlaps):
            # a true positive per distinct best true segment that some prediction reaches (the greedy pass)
            matched = np.unique(best_true[best_iou >= overlap])
            tp = np.bincount(t_seq[matched], minlength=s)
            out[:, k] = np.stack([tp, n_pred - tp, n_true - tp], axis=1)
        return out

    def edit_scores(self, background: int | None) -> np.ndarray:
        """Edit score of every sequence, float64 ``[S]`` (see :func:`edit_score`)."""
        p_label, _, _, p_seq = self.segments("pred", background)
        t_label, _, _, t_seq = self.segments("true", background)
        s = self.num_sequences
        p_off = np.zeros(s + 1, dtype=np.int64)
        np.cumsum(np.bincount(p_seq, minlength=s), out=p_off[1:])
        t_off = np.zeros(s + 1, dtype=np.int64)
        np.cumsum(np.bincount(t_seq, minlength=s), out=t_off[1:])
        distance = _levenshtein_batch(p_label, p_off, t_label, t_off)
        longest = np.maximum(np.diff(p_off), np.diff(t_off))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(longest > 0, 1.0 - distance / np.maximum(longest, 1), 1.0)


def _levenshtein_batch(a: np.ndarray, a_off: np.ndarray, b: np.ndarray, b_off: np.ndarray, chunk: int = 256):
    """Levenshtein distances of many label-sequence pairs ``a[a_off[s]:a_off[s + 1]]``, ``b[b_off[s]:...]`` at once.

    Each pair is oriented so that its shorter sequence indexes the rows; pairs sorted by size are processed in chunks
    as one padded ``[chunk, columns]`` dynamic-programming table, a row at a time, so that the Python loop runs over
    the rows of a chunk's longest shorter sequence rather than over pairs; a pair leaves the table once its last row
    is done. Padding never changes a pair's entry: columns beyond its length lie to the right of the entry read.
    """
    ab = np.concatenate([a, b]).astype(np.int32, copy=False)
    la, lb = np.diff(a_off), np.diff(b_off)
    swap = la > lb
    rows_len, cols_len = np.where(swap, lb, la), np.where(swap, la, lb)
    rows_off = np.where(swap, b_off[:-1] + len(a), a_off[:-1])
    cols_off = np.where(swap, a_off[:-1], b_off[:-1] + len(a))
    out = np.zeros(len(la), dtype=np.int64)
    order = np.lexsort((rows_len, cols_len))
    for c0 in range(0, len(order), chunk):
        idx = order[c0 : c0 + chunk]
        idx = idx[np.argsort(-rows_len[idx], kind="stable")]  # longest rows first: the active pairs are a prefix
        r_len, c_len = rows_len[idx], cols_len[idx]
        n_rows, n_cols = int(r_len.max(initial=0)), int(c_len.max(initial=0))
        row_labels = _padded(ab, rows_off[idx], r_len, n_rows, fill=-1)  # the two fills never match a label
        col_labels = _padded(ab, cols_off[idx], c_len, n_cols, fill=-2)
        ramp = np.arange(n_cols + 1, dtype=np.int32)
        row = np.tile(ramp, (len(idx), 1))
        result = np.where(r_len == 0, c_len, 0)
        active = len(idx)
        for i in range(1, n_rows + 1):
            while active and r_len[active - 1] < i:
                active -= 1
            row = row[:active]
            cost = col_labels[:active] != row_labels[:active, i - 1 : i]
            nxt = np.empty_like(row)
            nxt[:, 0] = i
            np.minimum(row[:, 1:] + 1, row[:, :-1] + cost, out=nxt[:, 1:])
            # row[j] = min(nxt[j], row[j - 1] + 1): a running minimum of row - j, shifted back
            nxt -= ramp
            np.minimum.accumulate(nxt, axis=1, out=nxt)
            nxt += ramp
            row = nxt
            hit = np.flatnonzero(r_len[:active] == i)
            result[hit] = row[hit, c_len[hit]]
        out[idx] = result
    return out


def _padded(values: np.ndarray, offsets: np.ndarray, lengths: np.ndarray, width: int, *, fill: int) -> np.ndarray:
    """``values[offsets[i] : offsets[i] + lengths[i]]`` as the rows of a ``[len(offsets), width]`` array."""
    out = np.full((len(offsets), width), fill, dtype=values.dtype)
    total = int(lengths.sum())
    if total:
        r = np.repeat(np.arange(len(offsets)), lengths)
        c = np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        out[r, c] = values[np.repeat(offsets, lengths) + c]
    return out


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
    batch = _Batch(true_seqs, pred_seqs)
    if convention == "per-sequence":
        return _per_sequence_f1(batch.counts((overlap,), None)[:, 0])
    return _f1(*(int(v) for v in batch.counts((overlap,), background)[:, 0].sum(axis=0)))


def _per_sequence_f1(counts: np.ndarray) -> float:
    """Mean over sequences of the F1 of each row ``(tp, fp, fn)`` of ``counts`` (0.0 without sequences)."""
    scores = [_f1(tp, fp, fn) for tp, fp, fn in counts.tolist()]
    return float(np.mean(scores)) if scores else 0.0


def segmental_report(
    true_seqs: Sequence[np.ndarray],
    pred_seqs: Sequence[np.ndarray],
    *,
    overlaps: Sequence[float] = (0.10, 0.25, 0.50),
    background: int | None = IDLE,
) -> dict[str, dict[str, float]]:
    """Every segmental figure of both conventions in one pass over the sequences.

    ``{"per-sequence": {"f1@10": ..., "f1@25": ..., "f1@50": ..., "edit": ...}, "pooled": {...}}``: the same values
    as :func:`segmental_f1` for each overlap and convention, and :func:`edit_score` without a background
    (``"per-sequence"``) and with ``background`` (``"pooled"``).
    """
    for overlap in overlaps:
        if not 0 < overlap <= 1:
            raise ScoringError(f"overlap must be in (0, 1], got {overlap}")
    batch = _Batch(true_seqs, pred_seqs)
    out = {}
    for convention, bg in (("per-sequence", None), ("pooled", background)):
        counts = batch.counts(overlaps, bg)
        row = {}
        for k, overlap in enumerate(overlaps):
            if convention == "per-sequence":
                row[f"f1@{round(overlap * 100)}"] = _per_sequence_f1(counts[:, k])
            else:
                row[f"f1@{round(overlap * 100)}"] = _f1(*(int(v) for v in counts[:, k].sum(axis=0)))
        edits = batch.edit_scores(bg)
        row["edit"] = float(np.mean(edits)) if len(edits) else 0.0
        out[convention] = row
    return out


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
    scores = _Batch(true_seqs, pred_seqs).edit_scores(background)
    return float(np.mean(scores)) if len(scores) else 0.0
