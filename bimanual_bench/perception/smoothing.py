"""Temporal smoothing of an instance's 3D box, and its past box (stage 2).

Smoothing: each of the six box parameters is a Gaussian-weighted mean over the instance's stored observations of
the last 250 ms plus the current raw box, with weight ``N(Δt; 0, σ)``, ``σ = 250/3`` ms (so 3σ = 250 ms; the
normalising constant cancels, so the weights used are ``exp(−Δt² / 2σ²)``, 1 for the current box). The smoothed box
is what gets stored, so later frames average already-smoothed boxes (causal, partly recursive). At 30 fps the
relative weights of lags 0..7 frames are 1, .923, .726, .487, .278, .135, .056, .020; at 15 fps lags 0..3 frames
get 1, .726, .278, .056.

Past box: the smoothed box of the **oldest** stored observation within the last 333 ms; the current (smoothed) box
if there is none. "333 ms" is taken as 1/3 s (:data:`PAST_WINDOW_MS` = 1000/3 ms): the specification's own examples,
10 frames back at 30 fps and 5 at 15 fps, are exactly 1/3 s old, and a literal 333.0 ms would give 9 and 4.

Windows are inclusive (``Δt ≤ window``) up to a tolerance of 1e-6 ms, so timestamps computed in floating point do
not fall out of a window they sit exactly on.
"""

from __future__ import annotations

import math

import numpy as np

SMOOTHING_WINDOW_MS: float = 250.0
SMOOTHING_SIGMA_MS: float = 250.0 / 3.0
PAST_WINDOW_MS: float = 1000.0 / 3.0
TIME_EPS_MS: float = 1e-6


def gaussian_weights(lags_ms: np.ndarray, sigma_ms: float = SMOOTHING_SIGMA_MS) -> np.ndarray:
    """Relative weights ``exp(−Δt² / 2σ²)`` of observations ``lags_ms`` old (1 at lag 0)."""
    lags = np.asarray(lags_ms, dtype=np.float64)
    return np.exp(-(lags * lags) / (2.0 * sigma_ms * sigma_ms))


def frame_weights(
    fps: float, window_ms: float = SMOOTHING_WINDOW_MS, sigma_ms: float = SMOOTHING_SIGMA_MS
) -> np.ndarray:
    """The relative weights of lags 0, 1, 2, ... frames at ``fps`` that fall within the smoothing window."""
    frames = math.floor(window_ms * fps / 1000.0 + 1e-9)
    return gaussian_weights(np.arange(frames + 1) * (1000.0 / fps), sigma_ms)


def smooth_box(
    raw: np.ndarray,
    times: np.ndarray,
    boxes: np.ndarray,
    t_ms: float,
    *,
    window_ms: float = SMOOTHING_WINDOW_MS,
    sigma_ms: float = SMOOTHING_SIGMA_MS,
) -> np.ndarray:
    """The smoothed box ``[6]`` at ``t_ms`` from the raw box and the stored (smoothed) ``boxes [K, 6]`` at ``times``."""
    raw = np.asarray(raw, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    if len(times) == 0:
        return raw.copy()
    lags = t_ms - times
    use = lags <= window_ms + TIME_EPS_MS
    if not use.any():
        return raw.copy()
    w = gaussian_weights(lags[use], sigma_ms)
    return (w @ np.asarray(boxes, dtype=np.float64)[use] + raw) / (w.sum() + 1.0)


def past_box(
    times: np.ndarray, boxes: np.ndarray, t_ms: float, current: np.ndarray, *, window_ms: float = PAST_WINDOW_MS
) -> np.ndarray:
    """The stored box of the oldest observation within ``window_ms`` of ``t_ms``; ``current`` if there is none."""
    times = np.asarray(times, dtype=np.float64)
    if len(times):
        use = np.flatnonzero(t_ms - times <= window_ms + TIME_EPS_MS)
        if len(use):
            return np.asarray(boxes, dtype=np.float64)[use[np.argmin(times[use])]].copy()
    return np.asarray(current, dtype=np.float64).copy()
