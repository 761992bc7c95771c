"""Training samples of the paper's protocol: one hand of one frame, and the idle/hold subsampling rule.

A *sample* is one hand of one frame: the right hand's is the frame's windowed scene graph, the left hand's the
mirrored graph (:mod:`bimanual_bench.graphs`), its target that hand's action (−1 where unlabelled). The paper trains
on the labelled samples whose graph has an edge, and keeps only 1 in 3 *idle* and 1 in 3 *hold* samples (the 1st,
4th, 7th … of each, in the order the samples are drawn), so the two most frequent actions do not dominate.

The rule lives here so that every trainer applies the same one: the reference trainer
(``baselines.graph_network.training``) and :class:`bimanual_bench.torch.HandSamples` both call :func:`keep_one_in`.
This module needs only NumPy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import vocab

RIGHT, LEFT = 0, 1
SUBSAMPLED_ACTIONS: tuple[str, ...] = ("idle", "hold")
"""The actions the paper subsamples in training."""
KEEP_ONE_IN: int = 3
"""The paper keeps 1 in this many samples of each subsampled action."""


def keep_one_in(labels: np.ndarray, actions: Sequence[int], every: int = KEEP_ONE_IN) -> np.ndarray:
    """Mask that keeps, for each action id in ``actions``, its 1st, (1+every)th, … occurrence; all other samples."""
    labels = np.asarray(labels)
    keep = np.ones(len(labels), dtype=bool)
    for a in actions:
        where = np.flatnonzero(labels == a)
        keep[where] = (np.arange(len(where)) % every) == 0
    return keep


def action_ids(names: Sequence[str] = SUBSAMPLED_ACTIONS) -> tuple[int, ...]:
    """Action ids of action names (:data:`vocab.ACTION_ID`); a ``ValueError`` names an unknown one."""
    unknown = [n for n in names if n not in vocab.ACTION_ID]
    if unknown:
        raise ValueError(f"unknown actions {unknown}; expected some of {list(vocab.ACTION_ID)}")
    return tuple(vocab.ACTION_ID[n] for n in names)


@dataclass(frozen=True)
class Samples:
    """Samples as parallel arrays: global frame index, hand (0 right, 1 left = mirrored graph), action (−1 none)."""

    frames: np.ndarray
    hands: np.ndarray
    labels: np.ndarray

    def __len__(self) -> int:
        return len(self.frames)

    def take(self, index) -> Samples:
        return Samples(self.frames[index], self.hands[index], self.labels[index])


def recording_frames(dataset, keys: Sequence[str]) -> np.ndarray:
    """Global frame indices (into ``dataset.scene_graphs``) of every frame of the recordings ``keys``."""
    starts = dataset.scene_graphs.recording_starts
    parts = [np.arange(starts[i], starts[i + 1]) for i in (dataset.index(k) for k in keys)]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def hand_samples(dataset, keys: Sequence[str]) -> Samples:
    """Both hands' samples of every frame of ``keys`` (all right-hand samples first, then all left-hand ones)."""
    frames = recording_frames(dataset, keys)
    labels = dataset.scene_graphs.labels
    return Samples(
        np.concatenate([frames, frames]),
        np.repeat(np.array([RIGHT, LEFT]), len(frames)),
        np.concatenate([labels[RIGHT, frames], labels[LEFT, frames]]).astype(np.int64),
    )


__all__ = [
    "KEEP_ONE_IN",
    "LEFT",
    "RIGHT",
    "SUBSAMPLED_ACTIONS",
    "Samples",
    "action_ids",
    "hand_samples",
    "keep_one_in",
    "recording_frames",
]
