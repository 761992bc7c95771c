"""Framewise precision, recall and F1 with the paper's top-k rule (Table I of Dreher et al.).

Top-k: if the true class is among the ``k`` highest scores the frame counts as predicted correctly, otherwise as its
top-1 class. **Ties give no credit:** the true class is among the ``k`` highest only if it is there under every
ordering of tied scores, i.e. when the number of classes scoring strictly higher than it, plus the number of other
classes scoring exactly the same, is below ``k`` (:func:`true_class_rank`). So a constant agent (one-hot ``idle``)
gets no top-3 credit for *approach* or *retreat* from the eleven classes tied at 0 behind ``idle``. The top-1 class
itself is the arg-max with ties to the lower action id (a prediction must name one class), so a frame whose true
class is its top-1 class always counts as correct, for every ``k``. Frames whose label is ``-1`` (no action
associated) are skipped, as in the paper's protocol.

Macro averages: the paper's mean over the 14 classes when every class has support (``"all-classes"``); on frames
where some classes never occur (a subset such as ``bimacs-sim-mini-v1``, or a small fold) the mean over the classes
with support (``"supported-classes"``, scikit-learn's ``labels=`` the present classes), so that perfect predictions
score 1 rather than a fraction set by the absent classes. Every report names the averaging it used
(``macro_averaging``) and the classes without support (``classes_without_support``).
"""

from __future__ import annotations

import numpy as np

from .. import vocab
from ..errors import BimanualBenchError
from ..vocab import NUM_ACTIONS

MACRO_ALL_CLASSES = "all-classes"
"""Macro averages over all 14 classes (every class has support, or ``all_classes=True``): the paper's."""
MACRO_SUPPORTED_CLASSES = "supported-classes"
"""Macro averages over the classes with support only (some class never occurs in the scored frames)."""


class ScoringError(BimanualBenchError, ValueError):
    """Predictions or labels that cannot be scored; the message says which and why."""


def check_scores(
    y_true: np.ndarray, y_score: np.ndarray, *, where: str = "predictions"
) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``y_true`` int ``[n]`` (−1 or an action id) and ``y_score`` finite float ``[n, 14]``."""
    y_true = np.asarray(y_true)
    y_score = np.asarray(y_score)
    if y_true.ndim != 1 or not np.issubdtype(y_true.dtype, np.integer):
        raise ScoringError(f"{where}: labels must be a 1-D integer array, got {y_true.dtype} {y_true.shape}")
    if y_score.shape != (len(y_true), NUM_ACTIONS):
        raise ScoringError(f"{where}: scores must have shape ({len(y_true)}, {NUM_ACTIONS}), got {y_score.shape}")
    if not np.issubdtype(y_score.dtype, np.floating) and not np.issubdtype(y_score.dtype, np.integer):
        raise ScoringError(f"{where}: scores must be numbers, got dtype {y_score.dtype}")
    bad = ~np.isfinite(y_score).all(axis=1)
    if bad.any():
        raise ScoringError(
            f"{where}: {int(bad.sum())} frames have NaN or infinite scores (first: frame {int(np.argmax(bad))})"
        )
    out_of_range = (y_true < -1) | (y_true >= NUM_ACTIONS)
    if out_of_range.any():
        k = int(np.argmax(out_of_range))
        raise ScoringError(
            f"{where}: label {int(y_true[k])} at frame {k} is not -1 or an action id 0..{NUM_ACTIONS - 1}"
        )
    return y_true, y_score


def true_class_rank(y_true: np.ndarray, y_score: np.ndarray) -> np.ndarray:
    """0-based worst-case rank of the true class: classes scoring strictly higher plus the *other* classes scoring the
    same (ties count against it, whatever their ids). ``y_true`` must be ≥ 0. The top-k rule credits rank < k."""
    s = y_score[np.arange(len(y_true)), y_true][:, None]
    return (y_score >= s).sum(axis=1) - 1


def top1(y_score: np.ndarray) -> np.ndarray:
    """Arg-max action per frame; ties go to the lower action id."""
    return np.argmax(np.asarray(y_score), axis=1)


def resolve_top_k(y_true: np.ndarray, y_score: np.ndarray, top_k: int = 1) -> np.ndarray:
    """Per-frame predictions under the top-k rule: the true class when its worst-case rank (:func:`true_class_rank`)
    is < k, else the top-1 class (arg-max, ties to the lower id)."""
    y_true = np.asarray(y_true)
    pred = top1(y_score)
    if top_k > 1:
        pred = np.where(true_class_rank(y_true, y_score) < top_k, y_true, pred)
    return pred


def _prf(tp: np.ndarray, n_pred: np.ndarray, n_true: np.ndarray):
    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(n_pred > 0, tp / np.maximum(n_pred, 1), 0.0)
        recall = np.where(n_true > 0, tp / np.maximum(n_true, 1), 0.0)
        denom = precision + recall
        f1 = np.where(denom > 0, 2 * precision * recall / np.where(denom > 0, denom, 1), 0.0)
    return precision, recall, f1


def classification_report(
    y_true: np.ndarray, y_score: np.ndarray, *, top_k: int = 1, all_classes: bool = False
) -> dict:
    """Per-class and averaged precision, recall and F1 of scored frames under the top-k rule.

    Parameters
    ----------
    y_true : int array ``[n]``
        Action ids; ``-1`` marks an unlabelled frame, which is skipped.
    y_score : float array ``[n, 14]``
        Higher = more likely. Must be finite.
    top_k : int
        1 for the paper's "top prediction", 3 for its "top 3 predictions".
    all_classes : bool
        Macro averages over all 14 classes even when some have no support (absent classes count 0).

    Returns
    -------
    dict
        ``{"per_class": {action: {"precision", "recall", "f1", "support"}}, "micro": {...}, "macro": {...},
        "weighted": {...}, "top_k": k, "frames": n_scored, "macro_averaging": "all-classes" or
        "supported-classes", "classes_without_support": [action, ...]}``; values are fractions in [0, 1]. A class
        with no prediction (or no support) gets precision (or recall) 0, like scikit-learn's ``zero_division=0``;
        the macro average leaves out the classes without support unless ``all_classes`` (see the module doc).

    Examples
    --------
    >>> import numpy as np
    >>> scores = np.eye(14)[[0, 1, 1]]
    >>> classification_report(np.array([0, 1, 2]), scores)["micro"]["f1"]
    0.6666666666666666
    """
    if not isinstance(top_k, int | np.integer) or not 1 <= top_k <= NUM_ACTIONS:
        raise ScoringError(f"top_k must be an integer in 1..{NUM_ACTIONS}, got {top_k!r}")
    y_true, y_score = check_scores(y_true, y_score)
    keep = y_true >= 0
    y_true, y_score = y_true[keep], y_score[keep]
    return report_from_predictions(y_true, resolve_top_k(y_true, y_score, top_k), top_k=top_k, all_classes=all_classes)


def report_from_predictions(y_true: np.ndarray, pred: np.ndarray, *, top_k: int = 1, all_classes: bool = False) -> dict:
    """:func:`classification_report` of labelled frames whose top-k rule is already resolved.

    ``y_true`` holds action ids only (no −1) and ``pred`` the predictions under the top-k rule
    (:func:`resolve_top_k`); ``top_k`` is only recorded. The official scorer resolves each frame once and reuses the
    predictions for pooled, per-fold and confusion figures.
    """
    y_true = np.asarray(y_true)
    pred = np.asarray(pred)
    n_true = np.bincount(y_true, minlength=NUM_ACTIONS).astype(np.float64)
    n_pred = np.bincount(pred, minlength=NUM_ACTIONS).astype(np.float64)
    tp = np.bincount(y_true[pred == y_true], minlength=NUM_ACTIONS).astype(np.float64)
    precision, recall, f1 = _prf(tp, n_pred, n_true)
    micro_p, micro_r, micro_f = _prf(tp.sum(), n_pred.sum(), n_true.sum())
    total = n_true.sum()
    weights = n_true / total if total else np.zeros(NUM_ACTIONS)
    supported = n_true > 0
    # the classes the macro average runs over: all 14 unless some (not all) have no support
    over = supported if supported.any() and not supported.all() and not all_classes else np.ones(NUM_ACTIONS, bool)

    def avg(w: np.ndarray) -> dict:
        return {"precision": float(precision @ w), "recall": float(recall @ w), "f1": float(f1 @ w)}

    return {
        "per_class": {
            name: {
                "precision": float(precision[i]),
                "recall": float(recall[i]),
                "f1": float(f1[i]),
                "support": int(n_true[i]),
            }
            for i, name in enumerate(vocab.ACTIONS)
        },
        "micro": {"precision": float(micro_p), "recall": float(micro_r), "f1": float(micro_f)},
        "macro": {
            "precision": float(precision[over].mean()),
            "recall": float(recall[over].mean()),
            "f1": float(f1[over].mean()),
        },
        "weighted": avg(weights),
        "top_k": int(top_k),
        "frames": int(len(y_true)),
        "macro_averaging": MACRO_ALL_CLASSES if over.all() else MACRO_SUPPORTED_CLASSES,
        "classes_without_support": [vocab.ACTIONS[i] for i in np.flatnonzero(~supported)],
    }


def confusion_matrix(y_true: np.ndarray, y_score: np.ndarray, *, top_k: int = 1, normalize: bool = True) -> np.ndarray:
    """Confusion matrix ``[14, 14]`` (rows: true class, columns: top-k-resolved prediction), row-normalised."""
    y_true, y_score = check_scores(y_true, y_score)
    keep = y_true >= 0
    y_true, y_score = y_true[keep], y_score[keep]
    return confusion_from_predictions(y_true, resolve_top_k(y_true, y_score, top_k), normalize=normalize)


def confusion_from_predictions(y_true: np.ndarray, pred: np.ndarray, *, normalize: bool = True) -> np.ndarray:
    """:func:`confusion_matrix` of labelled frames whose top-k rule is already resolved."""
    y_true = np.asarray(y_true, dtype=np.int64)
    pred = np.asarray(pred, dtype=np.int64)
    counts = np.bincount(y_true * NUM_ACTIONS + pred, minlength=NUM_ACTIONS**2).reshape(NUM_ACTIONS, NUM_ACTIONS)
    if not normalize:
        return counts
    rows = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, rows, out=np.zeros(counts.shape), where=rows > 0)
