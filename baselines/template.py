"""Evaluate your own classifier: the smallest honest baseline, as a template to copy.

The model: for the hand being classified, the *bag of relations* between that hand and each object class in the
current frame — 16 classes × 16 relation bits, 1 where the hand node has an edge with that bit to a node of that
class — fed to a small MLP. The left hand is classified on the mirrored graph, so one model serves both hands.

The agent implements :func:`bimanual_bench.evaluate`'s interface: ``act(observation, info) -> scores [2, 14]``
(row 0 right hand, row 1 left), plus ``act_batch`` for a whole episode. Train one agent per fold on that fold's
training recordings only, run it on the fold's test recordings, then score everything with the official scorer::

    import bimanual_bench
    from bimanual_bench.evaluation import evaluate
    from bimanual_bench.scoring import score
    from baselines.template import TemplateAgent

    dataset = bimanual_bench.load_dataset("bimacs-sim-v2")
    predictions = {}
    for fold in range(1, 7):
        agent = TemplateAgent.fit(dataset, dataset.fold(fold).train, seed=fold)
        predictions.update(evaluate(agent, dataset, folds=[fold], batched=True).predictions)
    print(score(predictions, dataset).table_i())

(``bimanual-bench-baselines template --dataset bimacs-sim-v2`` runs exactly this.)
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from bimanual_bench import vocab
from bimanual_bench.env import mirror_observation
from bimanual_bench.graphs import GraphBatch, edge_multi_hot
from bimanual_bench.samples import recording_frames

HAND = vocab.RIGHT_HAND  # the hand whose view a (possibly mirrored) graph shows
WINDOW = 1
"""Frames of context the per-frame baselines read (the template's and :mod:`.logistic`'s): the current frame only;
their agents ask the environment for this window."""
FEATURES = len(vocab.OBJECTS) * vocab.NUM_EDGE_FEATURES


def bag_of_relations(node_class, edges, senders, receivers, edge_graph, num_graphs) -> np.ndarray:
    """``[num_graphs, 256]``: 1 where the graph's right-hand node has an edge with bit ``b`` to a class-``c`` node."""
    node_class = np.asarray(node_class)
    from_hand = node_class[senders] == HAND
    e_idx, bit = np.nonzero(np.asarray(edges)[from_hand] > 0)
    cls = node_class[receivers[from_hand]][e_idx]
    flat = (edge_graph[from_hand][e_idx] * len(vocab.OBJECTS) + cls) * vocab.NUM_EDGE_FEATURES + bit
    counts = np.bincount(flat, minlength=num_graphs * FEATURES)
    return (counts > 0).astype(np.float32).reshape(num_graphs, FEATURES)


def batch_features(b: GraphBatch) -> np.ndarray:
    """Bag-of-relations features ``[B, 256]`` of every graph of a batch (dense features of the hand's edges only)."""
    hand = b.node_class[b.senders] == HAND
    edges = edge_multi_hot(b.edge_bits[hand])
    return bag_of_relations(b.node_class, edges, b.senders[hand], b.receivers[hand], b.edge_graph()[hand], b.num_graphs)


def observations_features(observations) -> np.ndarray:
    """Features ``[T, 2, 256]`` of observations: per observation the right hand's, then the left hand's (on the
    mirrored graph), all as one batch (:meth:`~bimanual_bench.graphs.GraphBatch.from_instances`)."""
    views = [v for obs in observations for v in (obs, mirror_observation(obs))]
    return batch_features(GraphBatch.from_instances(views)).reshape(-1, 2, FEATURES)


def observation_features(obs) -> np.ndarray:
    """Features ``[2, 256]`` of one observation: the right hand's, then the left hand's (on the mirrored graph)."""
    return observations_features([obs])[0]


def hand_features(dataset, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bag-of-relations features of ``frames`` for the right hand (the graph) and the left (the mirrored graph)."""
    right, left = (
        batch_features(dataset.scene_graphs.batch(frames, window=WINDOW, mirror=hand == 1)) for hand in (0, 1)
    )
    return right, left


class TemplateAgent:
    """A per-frame MLP over the bag of hand relations; an agent for :func:`bimanual_bench.evaluate`."""

    window = WINDOW  # frames of context wanted from the environment

    def __init__(self, net: nn.Module) -> None:
        self.net = net.eval()

    @classmethod
    def fit(cls, dataset, train_keys, *, seed: int = 0, epochs: int = 3, hidden: int = 64) -> TemplateAgent:
        """Train on both hands of every labelled frame of ``train_keys`` (never give it test recordings)."""
        frames = recording_frames(dataset, train_keys)
        graphs = dataset.scene_graphs
        x = np.concatenate(hand_features(dataset, frames))
        y = np.concatenate([graphs.labels[hand, frames] for hand in (0, 1)]).astype(np.int64)
        x, y = torch.from_numpy(x[y >= 0]), torch.from_numpy(y[y >= 0])
        torch.manual_seed(seed)
        net = nn.Sequential(nn.Linear(FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, vocab.NUM_ACTIONS))
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        gen = torch.Generator().manual_seed(seed)
        for _ in range(epochs):
            for idx in torch.randperm(len(y), generator=gen).split(256):
                loss = nn.functional.cross_entropy(net(x[idx]), y[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
        return cls(net)

    @torch.no_grad()
    def predict(self, dataset, keys) -> dict[str, np.ndarray]:
        """Scores ``[T, 2, 14]`` for every frame of ``keys`` straight from the dataset (e.g. its validation take)."""
        keys = list(keys)
        right, left = hand_features(dataset, recording_frames(dataset, keys))
        scores = torch.softmax(self.net(torch.from_numpy(np.stack([right, left], axis=1))), -1).numpy()
        bounds = np.cumsum([0] + [dataset[k].num_frames for k in keys])
        return {k: scores[a:b] for k, a, b in zip(keys, bounds[:-1], bounds[1:])}

    @torch.no_grad()
    def act(self, observation, info) -> np.ndarray:
        return torch.softmax(self.net(torch.from_numpy(observation_features(observation))), -1).numpy()

    @torch.no_grad()
    def act_batch(self, observations, infos) -> np.ndarray:
        x = torch.from_numpy(observations_features(observations))  # [T, 2, 256]
        return torch.softmax(self.net(x), -1).numpy()
