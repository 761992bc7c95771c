"""``score(predictions, dataset, folds)``: the paper's protocol end to end, and its tables and figures.

Scoring pools every test frame of the chosen folds and both hands (frames with no label are skipped), as the paper
does, and also gives the per-fold mean ± standard deviation (population std over folds). Segmental F1@{10,25,50}
is reported under both conventions (see :mod:`bimanual_bench.scoring.segmental`), computed on the top-1
predictions of each (recording, hand) sequence. Macro F1 averages over every class with support in the frames it
covers (all 14 on the full datasets; see :mod:`bimanual_bench.scoring.framewise`), and the report names the
classes without support and the averaging used.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tabulate import tabulate

from .. import vocab
from ..predictions import PredictionsError, check_predictions
from ..splits import FOLDS
from .framewise import (
    MACRO_ALL_CLASSES,
    NUM_ACTIONS,
    check_scores,
    classification_report,
    confusion_from_predictions,
    report_from_predictions,
    resolve_top_k,
    top1,
)
from .segmental import segmental_report

OVERLAPS: tuple[float, ...] = (0.10, 0.25, 0.50)


def _segmental(true_seqs: list[np.ndarray], pred_seqs: list[np.ndarray]) -> dict:
    """F1@{10,25,50} and edit of both conventions (per-sequence: every class; pooled: idle excluded)."""
    return segmental_report(true_seqs, pred_seqs, overlaps=OVERLAPS, background=0)


@dataclass(frozen=True)
class Report:
    """Everything the official scorer says about one set of predictions."""

    dataset_id: str
    content_hash: str
    folds: tuple[int, ...]
    top1: dict
    top3: dict
    per_fold: dict[int, dict]  # fold -> top1_macro_f1, top3_macro_f1 and that fold's classes_without_support
    segmental: dict
    confusion_top1: np.ndarray = field(repr=False)
    confusion_top3: np.ndarray = field(repr=False)

    def fold_mean_std(self, metric: str) -> tuple[float, float]:
        values = np.array([v[metric] for v in self.per_fold.values()])
        return float(values.mean()), float(values.std())

    def summary(self) -> dict:
        """The headline numbers (fractions); F1@k without a suffix is the per-sequence convention."""
        seq, pooled = self.segmental["per-sequence"], self.segmental["pooled"]
        out = {
            "top1_macro_f1": self.top1["macro"]["f1"],
            "top3_macro_f1": self.top3["macro"]["f1"],
            "top1_micro_f1": self.top1["micro"]["f1"],
            "top3_micro_f1": self.top3["micro"]["f1"],
        }
        for k in ("f1@10", "f1@25", "f1@50"):
            out[k] = seq[k]
            out[f"{k}_pooled"] = pooled[k]
        out["edit"] = seq["edit"]
        out["edit_pooled"] = pooled["edit"]
        for metric in ("top1_macro_f1", "top3_macro_f1"):
            mean, std = self.fold_mean_std(metric)
            out[f"{metric}_fold_mean"], out[f"{metric}_fold_std"] = mean, std
        return out

    def macro_note(self) -> str:
        """One line: which classes the macro averages run over, and which classes had no support."""
        absent = self.top1["classes_without_support"]
        if self.top1["macro_averaging"] == MACRO_ALL_CLASSES:
            tail = f" ({len(absent)} without support count 0)" if absent else " (every class has support)"
            return f"macro averages over all {NUM_ACTIONS} classes{tail}"
        return (
            f"macro averages over the {NUM_ACTIONS - len(absent)} classes with support; no support: "
            f"{', '.join(absent)} (averaging: {self.top1['macro_averaging']})"
        )

    def to_dict(self) -> dict:
        """JSON-able full report (headline numbers at the top level)."""
        return {
            **self.summary(),
            "macro_averaging": self.top1["macro_averaging"],
            "classes_without_support": self.top1["classes_without_support"],
            "dataset": self.dataset_id,
            "content_hash": self.content_hash,
            "folds": list(self.folds),
            "segmental_conventions": {
                "per-sequence": "F1@k per (recording, hand) sequence, averaged; every class counts",
                "pooled": "TP/FP/FN summed over sequences; idle excluded as background",
            },
            "top1": self.top1,
            "top3": self.top3,
            "per_fold": {str(k): v for k, v in self.per_fold.items()},
            "segmental": self.segmental,
            "confusion_top1": self.confusion_top1.round(6).tolist(),
            "confusion_top3": self.confusion_top3.round(6).tolist(),
        }

    def table_i(self, tablefmt: str = "github") -> str:
        """The paper's Table I: per class precision / recall / F1, top prediction | top 3 predictions."""
        rows = []
        for name in vocab.ACTIONS:
            a, b = self.top1["per_class"][name], self.top3["per_class"][name]
            rows.append([name, a["precision"], a["recall"], a["f1"], b["precision"], b["recall"], b["f1"]])
        for avg in ("micro", "macro", "weighted"):
            a, b = self.top1[avg], self.top3[avg]
            rows.append([f"{avg} avg", a["precision"], a["recall"], a["f1"], b["precision"], b["recall"], b["f1"]])
        headers = ["class", "P", "R", "F1", "P@3", "R@3", "F1@3"]
        return tabulate(rows, headers=headers, tablefmt=tablefmt, floatfmt=".2f")

    def table_ii_row(self, name: str) -> list:
        s = self.summary()
        return [
            name,
            s["top1_macro_f1"],
            s["top3_macro_f1"],
            f"{s['top1_macro_f1_fold_mean']:.2f} ± {s['top1_macro_f1_fold_std']:.2f}",
            s["f1@10"],
            s["f1@25"],
            s["f1@50"],
        ]


TABLE_II_HEADERS = ["model", "macro F1", "macro F1@3", "macro F1 per fold", "F1@10", "F1@25", "F1@50"]

PAPER_TABLE_II: dict[str, tuple[str, float, float]] = {
    "reference": ("reference", 0.63, 0.86),
    "contact": ("contact", 0.46, 0.73),
    "sizes": ("centroids (its code: sizes)", 0.31, 0.55),
    "no-temporal": ("no temporal", 0.60, 0.84),
}
"""The paper's Table II on the real data (top-1 / top-3 macro F1) by the benchmark's model name, with the paper's
own column name. Its *centroids* number came from the released code, which put the boxes' side lengths on the nodes:
the benchmark's ``sizes`` model; ``centroids`` (the paper's definition) has no published number."""


PAPER_TABLE_I_F1: dict[str, tuple[float, float]] = {
    "idle": (0.78, 0.96),
    "approach": (0.35, 0.86),
    "retreat": (0.38, 0.81),
    "lift": (0.39, 0.74),
    "place": (0.38, 0.77),
    "hold": (0.72, 0.90),
    "pour": (0.66, 0.91),
    "cut": (0.70, 0.83),
    "hammer": (0.60, 0.79),
    "saw": (0.63, 0.79),
    "stir": (0.88, 0.98),
    "screw": (0.77, 0.89),
    "drink": (0.70, 0.94),
    "wipe": (0.82, 0.93),
}
"""The paper's Table I on the real data: per class F1 of the reference model, top-1 and top-3."""


def table_i_agreement(report: Report) -> dict[str, float]:
    """How a report's per-class F1 (top-1) compares with the paper's Table I: Pearson correlation and mean absolute
    difference over the classes with support, top-1 and top-3."""
    out: dict[str, float] = {}
    for k, (name, part) in enumerate((("top1", report.top1), ("top3", report.top3))):
        classes = [c for c in PAPER_TABLE_I_F1 if part["per_class"][c]["support"] > 0]
        ours = np.array([part["per_class"][c]["f1"] for c in classes])
        paper = np.array([PAPER_TABLE_I_F1[c][k] for c in classes])
        out[f"{name}_pearson"] = float(np.corrcoef(ours, paper)[0, 1]) if len(classes) > 1 else float("nan")
        out[f"{name}_mad"] = float(np.abs(ours - paper).mean()) if classes else float("nan")
        out[f"{name}_classes"] = len(classes)
    return out


def table_ii(reports: Mapping[str, Report], tablefmt: str = "github", *, paper: bool = False) -> str:
    """The paper's Table II (macro F1, top-1 / top-3) for several models, with segmental F1 (per-sequence).

    ``paper``: also a row ``paper (real data): <its column>`` with the paper's published numbers for each model of
    ``reports`` that has one (:data:`PAPER_TABLE_II`), under the same columns.
    """
    rows = [r.table_ii_row(name) for name, r in reports.items()]
    if paper:
        rows += [
            [f"paper (real data): {PAPER_TABLE_II[n][0]}", *PAPER_TABLE_II[n][1:], "", "", "", ""]
            for n in reports
            if n in PAPER_TABLE_II
        ]
    return tabulate(rows, headers=TABLE_II_HEADERS, tablefmt=tablefmt, floatfmt=".2f")


def _pooled(predictions: Mapping[str, np.ndarray], dataset, keys: list[str]):
    """Labels ``[n]`` and scores ``[n, 14]`` of every (frame, hand) of ``keys``, frame-major (right, left)."""
    y_true = np.concatenate([dataset[k].labels.T.reshape(-1) for k in keys])
    y_score = np.concatenate([np.asarray(predictions[k]).reshape(-1, NUM_ACTIONS) for k in keys])
    return y_true.astype(np.int64), y_score


def _hand_sequences(dataset, keys: list[str], best: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """True and top-1 label sequences, one per (recording, hand), from the pooled frame-major top-1 ``best``."""
    true_seqs, pred_seqs = [], []
    start = 0
    for k in keys:
        labels = dataset[k].labels
        n = labels.shape[1]
        pred = best[start : start + 2 * n].reshape(n, 2)
        start += 2 * n
        for hand in range(2):
            true_seqs.append(labels[hand])
            pred_seqs.append(pred[:, hand])
    return true_seqs, pred_seqs


def recording_scores(predictions: Mapping[str, np.ndarray], dataset, keys: Iterable[str]) -> dict[str, float]:
    """The headline figures of :func:`score` over any recordings ``keys`` (e.g. a fold's validation take, which is
    no fold's test set): top-1 / top-3 macro F1 of their labelled (frame, hand) pairs and the per-sequence F1@k."""
    keys = list(keys)
    missing = [k for k in keys if k not in predictions]
    if missing:
        raise PredictionsError(f"no predictions for {len(missing)} recording(s), e.g. {missing[0]!r}")
    for k in keys:
        expected = (dataset[k].num_frames, 2, NUM_ACTIONS)
        if np.shape(predictions[k]) != expected:
            raise PredictionsError(f"{k}: predictions of shape {np.shape(predictions[k])}, expected {expected}")
    y_true, y_score = check_scores(*_pooled(predictions, dataset, keys))
    best = top1(y_score)
    labelled = y_true >= 0
    seq = _segmental(*_hand_sequences(dataset, keys, best))["per-sequence"]
    return {
        "top1_macro_f1": float(classification_report(y_true[labelled], y_score[labelled], top_k=1)["macro"]["f1"]),
        "top3_macro_f1": float(classification_report(y_true[labelled], y_score[labelled], top_k=3)["macro"]["f1"]),
        **{k: float(seq[k]) for k in ("f1@10", "f1@25", "f1@50")},
    }


def score(predictions: Mapping[str, np.ndarray], dataset, folds: Iterable[int] = FOLDS) -> Report:
    """Score predictions (recording key → ``[T, 2, 14]`` scores, rows right/left hand) by the paper's protocol.

    Every (frame, hand) is ranked once; the pooled, per-fold and confusion figures all reuse those predictions (each
    equals :func:`classification_report` / :func:`confusion_matrix` on the corresponding frames).
    """
    folds = tuple(folds)
    keys = check_predictions(predictions, dataset, folds)
    y_true, y_score = _pooled(predictions, dataset, keys)  # the keys run fold by fold
    y_true, y_score = check_scores(y_true, y_score)
    best = top1(y_score)  # ties to the lower action id, whatever the score dtype (widening is exact)
    labelled = y_true >= 0
    t = y_true[labelled]
    p1 = best[labelled]
    p3 = resolve_top_k(t, y_score[labelled], 3)  # the one top-k rule (framewise), as classification_report uses

    # per fold: its keys are a contiguous run of the pooled rows
    rows_per_fold = [2 * sum(dataset[k].num_frames for k in dataset.fold(f).test) for f in folds]
    bounds = np.zeros(len(folds) + 1, dtype=np.int64)
    np.cumsum(rows_per_fold, out=bounds[1:])
    labelled_before = np.zeros(len(y_true) + 1, dtype=np.int64)
    np.cumsum(labelled, out=labelled_before[1:])
    per_fold = {}
    for f, a, b in zip(folds, labelled_before[bounds[:-1]], labelled_before[bounds[1:]]):
        r1 = report_from_predictions(t[a:b], p1[a:b], top_k=1)
        per_fold[f] = {
            "top1_macro_f1": r1["macro"]["f1"],
            "top3_macro_f1": report_from_predictions(t[a:b], p3[a:b], top_k=3)["macro"]["f1"],
            "classes_without_support": r1["classes_without_support"],
        }

    true_seqs, pred_seqs = _hand_sequences(dataset, keys, best)
    return Report(
        dataset_id=dataset.id,
        content_hash=dataset.content_hash,
        folds=folds,
        top1=report_from_predictions(t, p1, top_k=1),
        top3=report_from_predictions(t, p3, top_k=3),
        per_fold=per_fold,
        segmental=_segmental(true_seqs, pred_seqs),
        confusion_top1=confusion_from_predictions(t, p1),
        confusion_top3=confusion_from_predictions(t, p3),
    )


# -- figures ----------------------------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_confusion(matrix: np.ndarray, path: str | Path, *, title: str = "") -> Path:
    """A row-normalised confusion matrix as a PNG (rows: true action, columns: predicted)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 6.5), dpi=110)
    im = ax.imshow(matrix, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(NUM_ACTIONS), vocab.ACTIONS, rotation=60, ha="right")
    ax.set_yticks(range(NUM_ACTIONS), vocab.ACTIONS)
    for i in range(NUM_ACTIONS):
        for j in range(NUM_ACTIONS):
            if matrix[i, j] >= 0.005:
                colour = "white" if matrix[i, j] > 0.5 else "black"
                ax.text(j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=6, color=colour)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_timeline(dataset, predictions: Mapping[str, np.ndarray], key: str, path: str | Path) -> Path:
    """Action segments of one recording, true vs. top-1 predicted, for both hands (the paper's qualitative figure)."""
    plt = _pyplot()
    from matplotlib.patches import Patch

    labels = dataset.labels(key)
    pred = top1(np.asarray(predictions[key]).reshape(-1, NUM_ACTIONS)).reshape(-1, 2).T
    cmap = plt.get_cmap("tab20", NUM_ACTIONS)
    rows = [
        ("right: true", labels[0]),
        ("right: predicted", pred[0]),
        ("left: true", labels[1]),
        ("left: predicted", pred[1]),
    ]
    fig, ax = plt.subplots(figsize=(11, 3.2), dpi=110)
    fps = dataset[key].fps
    for y, (_, seq) in enumerate(rows):
        seq = np.asarray(seq)
        change = np.flatnonzero(np.diff(seq)) + 1
        starts, ends = np.r_[0, change], np.r_[change, len(seq)]
        for s, e in zip(starts, ends):
            a = int(seq[s])
            style = {"facecolors": "white", "hatch": "///", "edgecolor": "grey"} if a < 0 else {"facecolors": cmap(a)}
            ax.broken_barh([(s / fps, (e - s) / fps)], (y - 0.4, 0.8), **style)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_title(key)
    handles = [Patch(color=cmap(i), label=name) for i, name in enumerate(vocab.ACTIONS)]
    handles.append(Patch(facecolor="white", hatch="///", edgecolor="grey", label="no label"))
    ax.legend(handles=handles, ncol=8, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3), frameon=False)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
