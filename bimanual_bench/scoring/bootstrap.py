"""Confidence for top-1 macro F1: a bootstrap over recordings, stratified by test subject, and its paired test.

**Definition** (``stratified-recordings/1``). The sample is the set of scored recordings (every test recording of
the 6 folds; the pooled predictions). One resample draws, for each test subject with ``n`` recordings, ``n`` of that
subject's recordings with replacement (whole recordings: frames of a recording are not independent), and scores the
pooled (frame, hand) pairs of the drawn recordings — a recording drawn twice counts twice — with the official
top-1 macro F1, classes without support in the resample treated as the scorer treats them
(:func:`~bimanual_bench.scoring.framewise.report_from_predictions`). The draws come from
``numpy.random.default_rng(seed)``, subject by subject in increasing subject number, recordings in dataset order:
with the same recordings (a dataset's content hash) every entry gets the same draws, which makes the comparison of
two entries *paired*. The interval is the percentile interval (2.5 %, 97.5 %) of :data:`RESAMPLES` replicates.

**Several seeds.** An entry made of several training runs (seeds) scores each run on the same resample and
averages: a replicate is the mean over runs of their pooled top-1 macro F1, the distribution of the entry's
headline (the seed mean) under resampling of the test recordings. The spread over seeds is reported beside it
(:func:`mean_std`), not mixed into the interval.

**Fast.** Macro F1 over pooled frames depends only on the pooled per-class counts (true positives, predictions,
support), and those are sums over recordings. Each recording's counts are computed once
(:func:`recording_counts`); a resample is a weight per recording (how often it was drawn), and its counts are one
matrix product. The per-class precision, recall and F1 use the scorer's own arithmetic, and the mean over the
classes is taken per replicate as the scorer takes it, so the full sample gives exactly the official number.

**Paired test** (:func:`paired_test`): the replicates of two entries on the same draws, differenced; the difference
is significant at 95 % when its percentile interval excludes 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import BimanualBenchError
from ..recording import parse_key
from ..vocab import NUM_ACTIONS
from .framewise import _prf

METHOD = "stratified-recordings/1"
"""The bootstrap's definition (module doc); a stored block of another method is never compared with this one."""
RESAMPLES = 2000
SEED = 0
LEVEL = 0.95


class BootstrapError(BimanualBenchError, ValueError):
    """Counts or replicates that cannot be resampled or compared; the message says which and why."""


def counts_from_predictions(y_true: Sequence[np.ndarray], pred: Sequence[np.ndarray]) -> np.ndarray:
    """Per-recording counts ``[R, 3, 14]`` (true positives, predictions, support per class) from each recording's
    labels and top-1 predictions (1-D, any length; labels −1 are skipped)."""
    if len(y_true) != len(pred):
        raise BootstrapError(f"{len(y_true)} label arrays but {len(pred)} prediction arrays")
    rec = np.concatenate([np.full(np.size(t), r, np.int64) for r, t in enumerate(y_true)] or [np.zeros(0, np.int64)])
    t = np.concatenate([np.asarray(a, np.int64).reshape(-1) for a in y_true] or [np.zeros(0, np.int64)])
    p = np.concatenate([np.asarray(a, np.int64).reshape(-1) for a in pred] or [np.zeros(0, np.int64)])
    if t.shape != p.shape:
        raise BootstrapError("every recording needs as many predictions as labels")
    keep = t >= 0
    rec, t, p = rec[keep], t[keep], p[keep]
    size = len(y_true) * NUM_ACTIONS
    out = np.zeros((len(y_true), 3, NUM_ACTIONS), np.int64)
    out[:, 0] = np.bincount(rec[p == t] * NUM_ACTIONS + t[p == t], minlength=size).reshape(-1, NUM_ACTIONS)
    out[:, 1] = np.bincount(rec * NUM_ACTIONS + p, minlength=size).reshape(-1, NUM_ACTIONS)
    out[:, 2] = np.bincount(rec * NUM_ACTIONS + t, minlength=size).reshape(-1, NUM_ACTIONS)
    return out


def recording_counts(compact, dataset) -> tuple[np.ndarray, np.ndarray]:
    """``(counts [R, 3, 14], subjects [R])`` of a leaderboard entry's compact predictions (their top-1 action is
    the first of the top 3, exactly the scorer's arg-max of the reconstructed scores), recordings in the order of
    ``compact.keys`` (dataset order)."""
    labels = [dataset[k].labels for k in compact.keys]
    rows = [np.flatnonzero(compact.recording == r) for r in range(len(compact.keys))]
    y_true = [lab[:, compact.frame[i]].T for lab, i in zip(labels, rows)]  # [n, 2]: (frame, hand)
    pred = [compact.top3[i, :, 0] for i in rows]
    subjects = np.array([parse_key(k)[0] for k in compact.keys], np.int64)
    return counts_from_predictions(y_true, pred), subjects


def draws(subjects: Sequence[int], resamples: int = RESAMPLES, seed: int = SEED) -> np.ndarray:
    """Indices ``[resamples, R]`` of the recordings each resample draws: for every subject (increasing), as many
    of its recordings as it has, with replacement, from ``default_rng(seed)``."""
    subjects = np.asarray(subjects)
    if subjects.ndim != 1 or not len(subjects):
        raise BootstrapError("the bootstrap needs at least one recording (subjects must be a non-empty 1-D array)")
    if not isinstance(resamples, int) or resamples < 1:
        raise BootstrapError(f"resamples must be a positive integer, got {resamples!r}")
    rng = np.random.default_rng(seed)
    parts = []
    for s in np.unique(subjects):
        members = np.flatnonzero(subjects == s)
        parts.append(members[rng.integers(0, len(members), size=(resamples, len(members)))])
    return np.concatenate(parts, axis=1)


def weights(indices: np.ndarray, n_recordings: int) -> np.ndarray:
    """How often each recording is drawn in each resample: ``[resamples, R]`` from :func:`draws`' indices."""
    b = np.arange(len(indices))[:, None] * n_recordings
    flat = np.bincount((b + indices).reshape(-1), minlength=len(indices) * n_recordings)
    return flat.reshape(len(indices), n_recordings)


def macro_f1(pooled: np.ndarray) -> np.ndarray:
    """Top-1 macro F1 of pooled counts ``[..., 3, 14]`` (tp, predictions, support), as the official scorer computes
    it: classes without support are left out of the mean unless none or all have support."""
    pooled = np.asarray(pooled)
    flat = pooled.reshape(-1, 3, NUM_ACTIONS).astype(np.float64)
    _, _, f1 = _prf(flat[:, 0], flat[:, 1], flat[:, 2])
    supported = flat[:, 2] > 0
    some = supported.any(axis=1) & ~supported.all(axis=1)
    over = np.where(some[:, None], supported, True)
    # the scorer's mean of a 1-D selection, per replicate: bit-identical on the full sample
    out = np.fromiter((row[m].mean() for row, m in zip(f1, over)), np.float64, count=len(flat))
    return out.reshape(pooled.shape[:-2])


def replicates(
    counts: np.ndarray, subjects: Sequence[int], *, resamples: int = RESAMPLES, seed: int = SEED
) -> np.ndarray:
    """Bootstrap replicates ``[resamples]`` of the seed-mean top-1 macro F1 from per-recording counts ``[R, 3, 14]``
    of one run or ``[S, R, 3, 14]`` of ``S`` runs (the same recordings)."""
    counts = np.asarray(counts, np.int64)
    if counts.ndim == 3:
        counts = counts[None]
    if counts.ndim != 4 or counts.shape[2:] != (3, NUM_ACTIONS) or counts.shape[1] != len(subjects):
        raise BootstrapError(
            f"counts must have shape [runs, {len(subjects)}, 3, {NUM_ACTIONS}] (one row per recording), "
            f"got {counts.shape}"
        )
    w = weights(draws(subjects, resamples, seed), counts.shape[1])
    pooled = np.einsum("br,srk->sbk", w, counts.reshape(*counts.shape[:2], -1)).reshape(
        counts.shape[0], resamples, 3, NUM_ACTIONS
    )
    return macro_f1(pooled).mean(axis=0)


def percentile_interval(values: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """The central ``level`` percentile interval of ``values`` (numpy's linear interpolation)."""
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(np.asarray(values, np.float64), [tail, 100 - tail])
    return float(lo), float(hi)


def bootstrap_block(
    counts: np.ndarray, subjects: Sequence[int], *, resamples: int = RESAMPLES, seed: int = SEED
) -> dict:
    """The ``bootstrap`` record of a leaderboard entry's ``scores.json``: the method, its parameters, the 95 %
    interval of the top-1 macro F1 and the replicates (kept for paired tests against other entries)."""
    rep = replicates(counts, subjects, resamples=resamples, seed=seed)
    counts = np.asarray(counts)
    return {
        "method": METHOD,
        "metric": "top1_macro_f1",
        "strata": "test subject",
        "recordings": int(len(subjects)),
        "runs": int(1 if counts.ndim == 3 else counts.shape[0]),
        "resamples": int(resamples),
        "seed": int(seed),
        "level": LEVEL,
        "interval": list(percentile_interval(rep)),
        "replicates": [float(x) for x in rep],
    }


def comparable(a: dict, b: dict) -> bool:
    """Whether two ``bootstrap`` blocks were drawn the same way on the same recordings (a paired test is valid)."""
    keys = ("method", "metric", "recordings", "resamples", "seed")
    return all(a.get(k) == b.get(k) for k in keys) and len(a.get("replicates", ())) == a.get("resamples")


def paired_test(a: Sequence[float], b: Sequence[float], level: float = LEVEL) -> dict:
    """Paired bootstrap of ``a - b`` from two entries' replicates on the same draws: the interval of the difference,
    whether it excludes 0 (significant at ``level``), and the two-sided bootstrap p-value."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 1 or not len(a):
        raise BootstrapError(f"paired replicates must be two equal 1-D arrays, got {a.shape} and {b.shape}")
    d = a - b
    lo, hi = percentile_interval(d, level)
    p = min(1.0, 2 * min(float(np.mean(d <= 0)), float(np.mean(d >= 0))))
    return {"interval": [lo, hi], "significant": bool(lo > 0 or hi < 0), "p_value": p}


def mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (ddof 1, as OGB reports over seeds) of per-seed figures; no std for one."""
    v = np.asarray(values, np.float64)
    if v.ndim != 1 or not len(v):
        raise BootstrapError("mean_std needs at least one value")
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else None)


__all__ = [
    "LEVEL",
    "METHOD",
    "RESAMPLES",
    "SEED",
    "BootstrapError",
    "bootstrap_block",
    "comparable",
    "counts_from_predictions",
    "draws",
    "macro_f1",
    "mean_std",
    "paired_test",
    "percentile_interval",
    "recording_counts",
    "replicates",
    "weights",
]
