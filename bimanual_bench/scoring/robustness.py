"""The robustness track's metrics: each (corruption, severity) cell scored, and the corruption errors of ImageNet-C.

A cell is one corrupted test set (:data:`bimanual_bench.registry.CORRUPTIONS`, severities 1..5), or ``clean`` (the
dataset itself). Per cell: the top-1 macro F1 over the labelled (frame, hand) pairs and the per-sequence F1@50 of
the top-1 sequences, as :func:`bimanual_bench.scoring.score` computes them (both depend on the top-1 action only).

With a fixed normaliser (the leaderboard's ``reference`` entry, quick preset), for corruption ``c``::

    CE_c     = sum_s (1 - F1[c, s]) / sum_s (1 - F1ref[c, s])
    rCE_c    = sum_s (F1[clean] - F1[c, s]) / sum_s (F1ref[clean] - F1ref[c, s])
    mCE      = 100 * mean of CE_c over the test corruptions     (the reference: 100)
    rel. mCE = 100 * mean of rCE_c over the test corruptions

and the same over the validation corruptions, reported apart. A relative error whose normaliser does not degrade
(a denominator <= 0) is undefined: ``None``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..registry import CORRUPTIONS, SEVERITIES, TEST_CORRUPTIONS, VALIDATION_CORRUPTIONS
from .framewise import report_from_predictions
from .report import PredictionsError
from .segmental import segmental_f1

CLEAN = "clean"
"""The cell of the uncorrupted dataset."""
CELL_METRICS: tuple[str, ...] = ("top1_macro_f1", "f1@50")
"""What each cell reports."""


def cell_name(corruption: str, severity: int) -> str:
    """``corruption/sK``: how files and tables name a cell."""
    if corruption not in CORRUPTIONS:
        raise PredictionsError(f"unknown corruption {corruption!r}; expected one of {list(CORRUPTIONS)}")
    if severity not in SEVERITIES:
        raise PredictionsError(f"severity must be one of {list(SEVERITIES)}, got {severity!r}")
    return f"{corruption}/s{severity}"


ALL_CELLS: tuple[str, ...] = (CLEAN, *(cell_name(c, s) for c in CORRUPTIONS for s in SEVERITIES))
"""Every cell of the track, in table order: clean, then each corruption's severities 1..5."""


def parse_cell(cell: str) -> tuple[str, int] | None:
    """``(corruption, severity)`` of a cell name, None for ``clean``; a ``PredictionsError`` for anything else."""
    if cell == CLEAN:
        return None
    if cell not in ALL_CELLS:
        raise PredictionsError(f"unknown robustness cell {cell!r}; expected 'clean' or '<corruption>/s<1..5>'")
    name, sev = cell.rsplit("/s", 1)
    return name, int(sev)


def cell_scores(dataset, top1: Mapping[str, np.ndarray], keys: Sequence[str] | None = None) -> dict[str, float]:
    """The cell's figures from top-1 actions ``[T, 2]`` per recording (all of ``keys``, default every recording of
    ``dataset``), scored against ``dataset``'s labels."""
    keys = list(dataset.keys if keys is None else keys)
    true_seqs, pred_seqs, t_all, p_all = [], [], [], []
    for k in keys:
        if k not in top1:
            raise PredictionsError(f"no robustness predictions for recording {k!r}")
        labels = dataset[k].labels
        pred = np.asarray(top1[k])
        if pred.shape != (labels.shape[1], 2):
            raise PredictionsError(f"{k}: top-1 actions of shape {pred.shape}, expected ({labels.shape[1]}, 2)")
        for hand in range(2):
            true_seqs.append(labels[hand])
            pred_seqs.append(pred[:, hand].astype(np.int64))
        t_all.append(labels.T.reshape(-1))
        p_all.append(pred.reshape(-1))
    t = np.concatenate(t_all).astype(np.int64)
    p = np.concatenate(p_all).astype(np.int64)
    labelled = t >= 0
    f1 = report_from_predictions(t[labelled], p[labelled], top_k=1)["macro"]["f1"]
    seg = segmental_f1(true_seqs, pred_seqs, overlap=0.5, convention="per-sequence")  # no edit score: not a cell figure
    return {"top1_macro_f1": float(f1), "f1@50": float(seg)}


def _ratio(num: float, den: float) -> float | None:
    return float(num / den) if den > 0 else None


def corruption_errors(
    cells: Mapping[str, Mapping[str, float]],
    reference: Mapping[str, Mapping[str, float]],
    *,
    metric: str = "top1_macro_f1",
) -> dict:
    """CE and relative CE per corruption, and their means over the test and the validation corruptions (x 100).

    ``cells`` and ``reference``: cell name -> figures (:func:`cell_scores`), each with every cell of
    :data:`ALL_CELLS`.
    """
    for what, table in (("entry", cells), ("normaliser", reference)):
        missing = [c for c in ALL_CELLS if c not in table]
        if missing:
            raise PredictionsError(f"the {what}'s robustness scores lack {len(missing)} cell(s), e.g. {missing[0]!r}")
    per = {}
    for name in CORRUPTIONS:
        f = np.array([cells[cell_name(name, s)][metric] for s in SEVERITIES])
        r = np.array([reference[cell_name(name, s)][metric] for s in SEVERITIES])
        per[name] = {
            "ce": _ratio(float(np.sum(1.0 - f)), float(np.sum(1.0 - r))),
            "relative_ce": _ratio(float(np.sum(cells[CLEAN][metric] - f)), float(np.sum(reference[CLEAN][metric] - r))),
        }

    def mean(names: Sequence[str], key: str) -> float | None:
        values = [per[n][key] for n in names]
        return None if any(v is None for v in values) else 100.0 * float(np.mean(values))

    return {
        "metric": metric,
        "per_corruption": per,
        "mce": mean(TEST_CORRUPTIONS, "ce"),
        "relative_mce": mean(TEST_CORRUPTIONS, "relative_ce"),
        "validation_mce": mean(VALIDATION_CORRUPTIONS, "ce"),
        "validation_relative_mce": mean(VALIDATION_CORRUPTIONS, "relative_ce"),
    }


__all__ = [
    "ALL_CELLS",
    "CELL_METRICS",
    "CLEAN",
    "cell_name",
    "cell_scores",
    "corruption_errors",
    "parse_cell",
]
