"""The official figures computed the plain way, independently of ``bimanual_bench.scoring``: frame by frame and
sequence by sequence in Python, rankings by ``np.argsort``, framewise figures by scikit-learn. Tests compare the
scorer (and the ``score`` command's printout) with these.

Conventions restated here: labelled (frame, hand) pairs are pooled over the test recordings; top-3 counts a frame
as its true class when that class is its top-1 class (arg-max, ties to the lower id) or scores strictly above the
fourth-highest score (in the first three under every ordering of ties), else as its top-1 class;
macro F1 averages over the classes with support (all 14 when every class occurs); the per-fold figure is the
macro F1 of each fold's test recordings, summarised by the mean and the population standard deviation. Segmental
F1@k per sequence: each (recording, hand) with its unlabelled frames removed, segments as maximal runs, MS-TCN's
greedy matching at IoU ≥ k, F1 of that sequence, mean over all sequences (every class counted); pooled: true and
false positives and false negatives summed over sequences, idle excluded.
"""

from __future__ import annotations

import numpy as np
from sklearn.metrics import precision_recall_fscore_support

LABELS = list(range(14))


def ranking(scores: np.ndarray) -> np.ndarray:
    """Action ids best first, ties to the lower id (a stable sort of the negated scores)."""
    return np.argsort(-np.asarray(scores), axis=-1, kind="stable")


def resolve(y_true: np.ndarray, y_score: np.ndarray, k: int) -> np.ndarray:
    """Top-k: credit when the true class is the top-1 class or beats the (k+1)-th highest score strictly."""
    ranked = ranking(y_score)
    y_score = np.asarray(y_score)
    own = y_score[np.arange(len(y_true)), y_true]
    beyond = -np.sort(-y_score, axis=1)[:, k] if k < y_score.shape[1] else np.full(len(y_true), -np.inf)
    return np.where((ranked[:, 0] == y_true) | (own > beyond), y_true, ranked[:, 0])


def labelled_pairs(dataset, predictions, keys) -> tuple[np.ndarray, np.ndarray]:
    """``(y_true, y_score)`` of every labelled (frame, hand) of ``keys``, built frame by frame."""
    y_true, y_score = [], []
    for key in keys:
        labels = dataset[key].labels
        for t in range(labels.shape[1]):
            for hand in range(2):
                if labels[hand, t] >= 0:
                    y_true.append(int(labels[hand, t]))
                    y_score.append(predictions[key][t, hand])
    return np.array(y_true, dtype=np.int64), np.array(y_score)


def framewise(y_true: np.ndarray, pred: np.ndarray) -> dict:
    """Per-class (all 14) and averaged precision / recall / F1 with scikit-learn; macro over the present classes."""
    present = sorted(set(y_true.tolist()))
    p, r, f, s = precision_recall_fscore_support(y_true, pred, labels=LABELS, zero_division=0)
    out = {"per_class": {"precision": p, "recall": r, "f1": f, "support": s}}
    for average, labels in (("micro", LABELS), ("macro", present), ("weighted", LABELS)):
        out[average] = dict(
            zip(
                ("precision", "recall", "f1"),
                precision_recall_fscore_support(y_true, pred, labels=labels, average=average, zero_division=0)[:3],
            )
        )
    out["absent"] = [c for c in LABELS if c not in present]
    return out


def macro_f1(dataset, predictions, keys, k: int) -> float:
    y_true, y_score = labelled_pairs(dataset, predictions, keys)
    return framewise(y_true, resolve(y_true, y_score, k))["macro"]["f1"]


def fold_mean_std(dataset, predictions, folds, k: int) -> tuple[float, float, list[float]]:
    values = [macro_f1(dataset, predictions, dataset.fold(f).test, k) for f in folds]
    return float(np.mean(values)), float(np.std(values)), values  # population std (ddof=0)


def _runs(seq) -> list[tuple[int, int, int]]:
    out = []
    for i, label in enumerate(seq):
        if out and out[-1][0] == label:
            out[-1] = (label, out[-1][1], i + 1)
        else:
            out.append((label, i, i + 1))
    return out


def _greedy(true_runs, pred_runs, overlap: float) -> tuple[int, int, int]:
    """MS-TCN's matching: each prediction takes its best-IoU same-class true segment if it reaches the overlap and
    nobody took it before."""
    taken = [False] * len(true_runs)
    tp = fp = 0
    for label, s, e in pred_runs:
        ious = [
            (min(e, te) - max(s, ts)) / (max(e, te) - min(s, ts)) if tl == label else 0.0 for tl, ts, te in true_runs
        ]
        best = int(np.argmax(ious)) if ious else -1
        if best >= 0 and ious[best] >= overlap and not taken[best]:
            taken[best] = True
            tp += 1
        else:
            fp += 1
    return tp, fp, len(true_runs) - sum(taken)


def _f1(tp: int, fp: int, fn: int) -> float:
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return 2 * p * r / (p + r) if p + r else 0.0


def _levenshtein(a: list, b: list) -> int:
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        prev, row = row, [i] + [0] * len(b)
        for j, y in enumerate(b, 1):
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (x != y))
    return row[-1]


def hand_sequences(dataset, predictions, keys):
    """``(true, top-1)`` label lists of every (recording, hand), unlabelled frames removed."""
    for key in keys:
        labels = dataset[key].labels
        top1 = ranking(predictions[key])[..., 0]  # [T, 2]
        for hand in range(2):
            keep = labels[hand] >= 0
            yield labels[hand][keep].tolist(), top1[:, hand][keep].tolist()


def segmental(dataset, predictions, keys) -> dict[str, dict[str, float]]:
    """F1@{10,25,50} and edit under both conventions, sequence by sequence."""
    out = {}
    seqs = list(hand_sequences(dataset, predictions, keys))
    for convention, background in (("per-sequence", None), ("pooled", 0)):
        row = {}
        for k in (10, 25, 50):
            counts = []
            for t, p in seqs:
                tr = [r for r in _runs(t) if r[0] != background]
                pr = [r for r in _runs(p) if r[0] != background]
                counts.append(_greedy(tr, pr, k / 100))
            if convention == "per-sequence":
                row[f"f1@{k}"] = float(np.mean([_f1(*c) for c in counts]))
            else:
                row[f"f1@{k}"] = _f1(*np.sum(counts, axis=0).tolist())
        edits = []
        for t, p in seqs:
            a = [r[0] for r in _runs(p) if r[0] != background]
            b = [r[0] for r in _runs(t) if r[0] != background]
            longest = max(len(a), len(b))
            edits.append(1.0 - _levenshtein(a, b) / longest if longest else 1.0)
        row["edit"] = float(np.mean(edits))
        out[convention] = row
    return out
