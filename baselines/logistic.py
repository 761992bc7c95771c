"""A linear baseline: scikit-learn's multinomial logistic regression on the hand's bag of relations of one frame.

The features are the template's (:func:`baselines.template.bag_of_relations`): for the hand being classified, 1
where it has an edge with relation bit ``b`` to a node of class ``c`` in the **current frame only** (16 × 16 = 256
binary features). The left hand is classified on the mirrored graph, so one model serves both hands. It is fit on
the labelled samples of every ``frame_stride``-th frame of the fold's training recordings (both hands; consecutive
frames are nearly identical, and a stride of 4 keeps the fit to seconds), never on validation or test recordings.

It is here to say how much of the task a linear model of the current frame's relations already solves: a graph
network with a temporal window has to beat it to justify its cost. ``bimanual-bench-baselines logistic --dataset
bimacs-sim-v2`` trains one per fold and scores them with the official scorer; ``submit --models logistic`` makes
the leaderboard entry.
"""

from __future__ import annotations

import numpy as np

from bimanual_bench import vocab
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.samples import recording_frames

from .template import FEATURES, WINDOW, hand_features, observation_features, observations_features


class LogisticAgent:
    """Logistic regression over the bag of hand relations; an agent for :func:`bimanual_bench.evaluate`."""

    window = WINDOW  # the current frame only

    def __init__(self, classifier) -> None:
        self.classifier = classifier
        classes = np.asarray(classifier.classes_)
        self._columns = classes.astype(np.int64)  # actions absent from the training data get score 0

    @classmethod
    def fit(
        cls, dataset, train_keys, *, seed: int = 0, frame_stride: int = 4, c: float = 1.0, max_iter: int = 1000
    ) -> LogisticAgent:
        """Fit on both hands of every ``frame_stride``-th labelled frame of ``train_keys`` (L2, strength ``1/c``)."""
        try:
            from sklearn.linear_model import LogisticRegression
        except ImportError:
            raise BimanualBenchError(
                'the logistic baseline needs scikit-learn: pip install -e ".[baselines]"'
            ) from None
        if frame_stride < 1:
            raise BimanualBenchError(f"frame_stride must be at least 1, got {frame_stride}")
        frames = recording_frames(dataset, train_keys)[::frame_stride]
        labels = dataset.scene_graphs.labels
        x = np.concatenate(hand_features(dataset, frames))
        y = np.concatenate([labels[hand, frames] for hand in (0, 1)]).astype(np.int64)
        keep = y >= 0
        if not keep.any():
            raise BimanualBenchError("no labelled training frame to fit the logistic baseline on")
        classifier = LogisticRegression(C=c, max_iter=max_iter, random_state=seed)
        classifier.fit(x[keep], y[keep])
        return cls(classifier)

    @property
    def parameters(self) -> int:
        """Weights and intercepts (14 × 256 + 14 when every action was seen in training)."""
        return int(self.classifier.coef_.size + self.classifier.intercept_.size)

    def _scores(self, x: np.ndarray) -> np.ndarray:
        """Class probabilities ``[n, 14]`` of feature rows ``[n, 256]``."""
        out = np.zeros((len(x), vocab.NUM_ACTIONS), dtype=np.float32)
        if len(x):
            out[:, self._columns] = self.classifier.predict_proba(x)
        return out

    def predict(self, dataset, keys) -> dict[str, np.ndarray]:
        """Scores ``[T, 2, 14]`` for every frame of ``keys`` straight from the dataset (e.g. its validation take)."""
        keys = list(keys)
        right, left = hand_features(dataset, recording_frames(dataset, keys))
        scores = self._scores(np.concatenate([right, left])).reshape(2, len(right), -1).transpose(1, 0, 2)
        bounds = np.cumsum([0] + [dataset[k].num_frames for k in keys])
        return {k: np.ascontiguousarray(scores[a:b]) for k, a, b in zip(keys, bounds[:-1], bounds[1:])}

    def act(self, observation, info) -> np.ndarray:
        return self._scores(observation_features(observation))

    def act_batch(self, observations, infos) -> np.ndarray:
        if not observations:
            return np.zeros((0, 2, vocab.NUM_ACTIONS), dtype=np.float32)
        x = observations_features(observations).reshape(-1, FEATURES)
        return self._scores(x).reshape(len(observations), 2, -1)
