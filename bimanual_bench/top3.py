"""The top-3 rule of stored predictions: full scores reduced to their three best action ids, and the scores that
rebuild the same ranking for the scorer (the compact format's ``top3`` array, :mod:`bimanual_bench.predictions`)."""

from __future__ import annotations

import numpy as np

from .vocab import NUM_ACTIONS

TOP_K = 3
NO_ACTION = 255
"""A second or third place that holds no action (its score tied across the third and fourth place)."""


def top3_from_scores(scores: np.ndarray) -> np.ndarray:
    """The three best action ids per row of ``scores [..., 14]``, best first (ties: lower id first); a second or
    third place whose score equals the fourth-best score is :data:`NO_ACTION` (in the top 3 only under some
    orderings of the ties, so the scorer gives it no top-3 credit)."""
    scores = np.asarray(scores)
    order = np.argsort(-scores, axis=-1, kind="stable")
    top = order[..., :TOP_K].astype(np.uint8)
    ranked = np.take_along_axis(scores, order[..., : TOP_K + 1], axis=-1)
    tied = ranked[..., :TOP_K] == ranked[..., TOP_K : TOP_K + 1]  # tied with the 4th place
    tied[..., 0] = False  # the top-1 class is the arg-max whatever its ties
    top[tied] = NO_ACTION
    return top


def scores_from_top3(top3: np.ndarray) -> np.ndarray:
    """Scores ``[..., 14]`` whose ranking starts with ``top3 [..., 3]``: 3, 2, 1 for the three, 0 elsewhere
    (:data:`NO_ACTION` places get nothing)."""
    top3 = np.asarray(top3, dtype=np.int64)
    out = np.zeros((*top3.shape[:-1], NUM_ACTIONS + 1), dtype=np.float32)  # the extra column takes NO_ACTION
    for rank in range(TOP_K):
        place = np.where(top3[..., rank : rank + 1] == NO_ACTION, NUM_ACTIONS, top3[..., rank : rank + 1])
        np.put_along_axis(out, place, float(TOP_K - rank), axis=-1)
    return np.ascontiguousarray(out[..., :NUM_ACTIONS])
