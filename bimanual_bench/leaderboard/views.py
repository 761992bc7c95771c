"""What the figures and the site show of an entry, read from its ``scores.json``: per-class F1, per-fold scores and
the confusion matrix, each the mean over an entry's runs (seeds) where it has several.

A one-run ``scores.json`` holds the scorer's report at the top level; a several-run one keeps each run's report in
``seed_runs`` (:mod:`.runs`), and these are averaged here, figure by figure, as the headline is.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..scoring.report import PAPER_TABLE_I_F1
from ..vocab import ACTIONS

PER_CLASS_FIELDS = ("precision", "recall", "f1", "support")


def run_reports(scores: Mapping) -> list[Mapping]:
    """Each run's full report: ``seed_runs`` of a several-run entry, else the document itself."""
    runs = scores.get("seed_runs")
    return list(runs) if isinstance(runs, list) and runs else [scores]


def per_class(scores: Mapping, part: str = "top1") -> dict[str, dict[str, float]]:
    """``{class: {precision, recall, f1, support}}`` of ``part`` (``top1`` or ``top3``) in the order of
    :data:`~bimanual_bench.vocab.ACTIONS`, each the mean over runs (support is the same in every run)."""
    reports = run_reports(scores)
    return {
        c: {k: float(np.mean([r[part]["per_class"][c][k] for r in reports])) for k in PER_CLASS_FIELDS} for c in ACTIONS
    }


def per_class_f1(scores: Mapping, part: str = "top1") -> list[float]:
    """The per-class F1 of ``part`` as a list in the order of ``ACTIONS``."""
    return [v["f1"] for v in per_class(scores, part).values()]


def paper_f1(part: str = "top1") -> list[float]:
    """The paper's Table I (real data) F1 of ``part`` in the order of ``ACTIONS``."""
    k = 0 if part == "top1" else 1
    return [PAPER_TABLE_I_F1[c][k] for c in ACTIONS]


def per_fold(scores: Mapping) -> dict[str, dict[str, float]]:
    """``{fold: {top1_macro_f1, top3_macro_f1}}``, the mean over runs."""
    reports = run_reports(scores)
    folds = list(reports[0]["per_fold"])
    return {
        f: {k: float(np.mean([r["per_fold"][f][k] for r in reports])) for k in ("top1_macro_f1", "top3_macro_f1")}
        for f in folds
    }


def confusion(scores: Mapping, part: str = "top1") -> list[list[float]]:
    """The row-normalised confusion matrix of ``part`` (rows: true class, columns: predicted, in the order of
    ``ACTIONS``), the mean over runs."""
    reports = run_reports(scores)
    return np.mean([np.asarray(r[f"confusion_{part}"], dtype=float) for r in reports], axis=0).tolist()


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points ``(latency, score)`` no other point beats (lower or equal latency and higher or equal
    score, one of them strictly), ordered by latency."""
    front = []
    for i, (x, y) in enumerate(points):
        dominated = any((x2 <= x and y2 >= y) and (x2 < x or y2 > y) for j, (x2, y2) in enumerate(points) if j != i)
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: (points[i][0], -points[i][1]))


__all__ = [
    "PER_CLASS_FIELDS",
    "confusion",
    "paper_f1",
    "pareto_front",
    "per_class",
    "per_class_f1",
    "per_fold",
    "run_reports",
]
