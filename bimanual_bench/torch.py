"""PyTorch data adapters: the training samples of a fold as a ``torch.utils.data.Dataset``, batched flat.

Bring your own model: :class:`HandSamples` is the paper's training set of one fold and split — one sample per hand
of each frame (:mod:`bimanual_bench.samples`: the right hand's windowed scene graph, the left hand's mirrored one),
the labelled samples with at least one edge, and (``subsample=True``, the paper's rule) only 1 in 3 *idle* and 1 in
3 *hold* samples, counted in a seeded random order, so a seed gives the same set. Items are cheap (frame, hand,
label) triples; :meth:`HandSamples.collate` cuts their windows in one vectorised call
(:meth:`bimanual_bench.graphs.SceneGraphs.batch`) and returns :class:`GraphTensors`, the flat batch as tensors —
node and edge features, ``senders``/``receivers`` into the batch's nodes, each node's graph index, the labels::

    from bimanual_bench.torch import HandSamples
    train = HandSamples(dataset, fold=1, split="train", window=10, seed=0)
    for batch in train.loader(batch_size=512, seed=0, num_workers=2):
        logits = model(batch)                     # [batch.num_graphs, 14]
        loss = F.cross_entropy(logits, batch.labels)

:func:`graph_tensors` converts any :class:`~bimanual_bench.graphs.GraphBatch` the same way (the input of
:class:`TorchAgent` by default: any ``nn.Module`` over such batches as an agent of :func:`bimanual_bench.evaluate`);
:mod:`bimanual_bench.pyg` converts to PyTorch Geometric.
This module imports torch; ``import bimanual_bench`` does not import it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader
from torch.utils.data import Dataset as TorchDataset

from . import samples as _rule
from .env import both_hands, check_window
from .graphs import (
    BOX_FEATURE_MODES,
    FEATURE_MODES,
    MIRRORING,
    WINDOW,
    GraphBatch,
    check_context,
    check_mirroring,
    class_count,
)
from .predictions import PredictionsError
from .samples import KEEP_ONE_IN, LEFT, SUBSAMPLED_ACTIONS, Samples, action_ids, hand_samples
from .splits import SPLITS, Fold, check_fold
from .vocab import NUM_ACTIONS

EDGE_COUNT_CHUNK = 4096
"""Samples per batch when counting the edges of every sample (to drop edgeless graphs): memory only."""


@dataclass(frozen=True, eq=False)
class GraphTensors:
    """A flat batch of graphs as tensors (the tensors of a :class:`~bimanual_bench.graphs.GraphBatch`).

    Graph ``g`` owns the nodes where ``node_graph == g``; ``senders``/``receivers`` index the batch's nodes.
    ``labels`` are the targets (−1 where unknown, e.g. at evaluation).
    """

    nodes: torch.Tensor  # float32 [V, F]: GraphBatch.node_features()
    edges: torch.Tensor  # float32 [E, 16]: GraphBatch.edge_features()
    senders: torch.Tensor  # int64 [E]
    receivers: torch.Tensor  # int64 [E]
    node_graph: torch.Tensor  # int64 [V]: the graph of each node
    n_node: torch.Tensor  # int64 [B]
    n_edge: torch.Tensor  # int64 [B]
    labels: torch.Tensor  # int64 [B]
    mirrored: torch.Tensor  # bool [B]: the left hand's view

    @property
    def num_graphs(self) -> int:
        return len(self.n_node)

    @property
    def edge_index(self) -> torch.Tensor:
        """``[2, E]``: senders over receivers (PyG's layout)."""
        return torch.stack([self.senders, self.receivers])

    def to(self, device: str | torch.device) -> GraphTensors:
        return GraphTensors(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})


def graph_tensors(batch: GraphBatch, labels: np.ndarray | Sequence[int] | None = None) -> GraphTensors:
    """The tensors of ``batch`` (dense features, as :meth:`GraphBatch.node_features` and
    :meth:`GraphBatch.edge_features` give them); ``labels`` one per graph, or −1."""
    b = batch.num_graphs
    labels = np.full(b, -1, dtype=np.int64) if labels is None else np.asarray(labels, dtype=np.int64)
    if labels.shape != (b,):
        raise ValueError(f"labels: one per graph ({b}), got shape {labels.shape}")
    return GraphTensors(
        nodes=torch.from_numpy(batch.node_features()),
        edges=torch.from_numpy(batch.edge_features()),
        senders=torch.from_numpy(np.ascontiguousarray(batch.senders, dtype=np.int64)),
        receivers=torch.from_numpy(np.ascontiguousarray(batch.receivers, dtype=np.int64)),
        node_graph=torch.from_numpy(batch.node_graph()),
        n_node=torch.from_numpy(np.ascontiguousarray(batch.n_node)),
        n_edge=torch.from_numpy(np.ascontiguousarray(batch.n_edge)),
        labels=torch.from_numpy(labels),
        mirrored=torch.from_numpy(np.asarray(batch.mirrored, dtype=bool).copy()),
    )


class HandSamples(TorchDataset):
    """The training samples of one fold (its number, or a :class:`~bimanual_bench.splits.Fold`) and split: item
    ``i`` is ``(global frame, hand, label)``; batch them with :meth:`collate` (or :meth:`loader`).

    ``window``, ``features`` and ``context`` say which scene graphs (:meth:`SceneGraphs.batch`; ``context`` needs a
    dataset that can give its boxes, :meth:`~bimanual_bench.data.Dataset.context_scene_graphs`); ``mirroring`` how
    the left hands' graphs are mirrored (:data:`bimanual_bench.graphs.MIRRORINGS`: the mirror image by default,
    ``"lateral-bits"`` for v1's graphs). The samples are the
    labelled ones with at least one edge; ``subsample`` keeps 1 in ``keep_one_in`` of each of ``subsampled``
    actions (the paper's rule, :func:`bimanual_bench.samples.keep_one_in`), counted in the order of a permutation
    drawn with ``seed``. The kept samples are in dataset order (right hands, then left hands).
    """

    def __init__(
        self,
        dataset,
        fold: int | Fold,
        split: str = "train",
        *,
        window: int = WINDOW,
        features: str = "all",
        context: Sequence[str] = (),
        subsample: bool = True,
        subsampled: Sequence[str] = SUBSAMPLED_ACTIONS,
        keep_one_in: int = KEEP_ONE_IN,
        seed: int = 0,
        mirroring: str = MIRRORING,
    ) -> None:
        self.mirroring = check_mirroring(mirroring)
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {list(SPLITS)}")
        if features not in FEATURE_MODES:
            raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
        if isinstance(fold, Fold):  # a trainer's fold as it was given (its keys are read, nothing else)
            self.fold, keys = fold.fold, fold.split(split)
        else:
            self.fold = check_fold(fold)
            keys = dataset.fold(self.fold).split(split)
        self.split = split
        self.window, self.features = int(window), features
        self.graphs = dataset.context_scene_graphs(context) if context else dataset.scene_graphs
        samples = hand_samples(dataset, keys)
        samples = samples.take(samples.labels >= 0)
        n_edge = np.zeros(len(samples), dtype=np.int64)
        for start in range(0, len(samples), EDGE_COUNT_CHUNK):
            part = samples.frames[start : start + EDGE_COUNT_CHUNK]
            # mirroring swaps bits but never clears one, so the unmirrored graph has the same edge count
            n_edge[start : start + EDGE_COUNT_CHUNK] = self.graphs.batch(part, window=window, features=features).n_edge
        rows = np.flatnonzero(n_edge > 0)
        if subsample:
            order = rows[np.random.default_rng(seed).permutation(len(rows))]
            rows = np.sort(order[_rule.keep_one_in(samples.labels[order], action_ids(subsampled), keep_one_in)])
        self.samples: Samples = samples.take(rows)

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> tuple[int, int, int]:
        s = self.samples
        return int(s.frames[i]), int(s.hands[i]), int(s.labels[i])

    def __getitems__(self, indices: Sequence[int]) -> Samples:
        """A batch of items at once (``DataLoader`` calls it): the samples as arrays, for :meth:`collate`."""
        return self.samples.take(np.asarray(indices, dtype=np.int64))

    def batch(self, samples: Samples) -> GraphBatch:
        """The samples' windowed scene graphs as one :class:`GraphBatch` (the left hands' mirrored)."""
        return self.graphs.batch(
            samples.frames,
            window=self.window,
            mirror=samples.hands == LEFT,
            features=self.features,
            mirroring=self.mirroring,
        )

    def collate(self, items: Samples | Sequence[tuple[int, int, int]]) -> GraphTensors:
        """The flat batch of ``items`` (a :class:`Samples`, or a list of items), as :class:`GraphTensors`."""
        if not isinstance(items, Samples):
            arr = np.asarray(items, dtype=np.int64).reshape(-1, 3)
            items = Samples(arr[:, 0], arr[:, 1], arr[:, 2])
        return graph_tensors(self.batch(items), items.labels)

    def loader(self, batch_size: int = 512, *, seed: int = 0, shuffle: bool = True, **kwargs) -> DataLoader:
        """A ``DataLoader`` of shuffled batches (the order drawn from ``seed``), collated by :meth:`collate`;
        ``kwargs`` go to ``DataLoader`` (e.g. ``num_workers``)."""
        generator = torch.Generator().manual_seed(seed)
        return DataLoader(
            self, batch_size=batch_size, shuffle=shuffle, generator=generator, collate_fn=self.collate, **kwargs
        )


class BothHandsAgent:
    """What every agent of scene graphs shares: both hands of a frame as one batch of two graphs
    (:meth:`hand_graphs`) and :meth:`act_batch` in chunks of at most ``chunk`` frames (memory only).

    A subclass sets ``features``, ``num_classes``, ``include_boxes``, ``mirroring`` and ``chunk`` and defines
    ``_scores(observations) -> [len(observations), 2, 14]``.
    """

    features: str
    num_classes: int
    include_boxes: bool
    mirroring: str
    chunk: int

    def hand_graphs(self, observations: Sequence) -> GraphBatch:
        """The right hand's graph and the left hand's mirror image of every observation, as one batch."""
        return both_hands(
            observations,
            features=self.features,
            num_classes=self.num_classes,
            include_boxes=self.include_boxes,
            mirroring=self.mirroring,
        )

    def _scores(self, observations: Sequence) -> np.ndarray:
        raise NotImplementedError

    def act_batch(self, observations: Sequence, infos: Sequence[dict]) -> np.ndarray:
        parts = [self._scores(observations[i : i + self.chunk]) for i in range(0, len(observations), self.chunk)]
        return np.concatenate(parts) if parts else np.zeros((0, 2, NUM_ACTIONS), dtype=np.float32)


class TorchAgent(BothHandsAgent):
    """Any ``torch.nn.Module`` that maps a batch of graphs to logits ``[num_graphs, 14]`` as an agent of
    :func:`bimanual_bench.evaluate`, online (``act``) and batched (``act_batch``).

    Both hands of a frame are one batch of two graphs, the observation (right hand) and its mirror image (left
    hand, :func:`bimanual_bench.env.both_hands`), as in the paper and the training samples of
    :class:`HandSamples`; ``to_input`` turns that :class:`~bimanual_bench.graphs.GraphBatch`
    into the model's input: :func:`graph_tensors` by default (the tensors ``HandSamples``
    batches carry), :func:`bimanual_bench.pyg.to_pyg` for a PyTorch Geometric model, or any callable. ``window``,
    ``context`` and ``features`` say which graphs the model was trained on (the runner makes the environment with
    them; a box feature mode asks it for the boxes); ``mirroring`` is the rule the left hand's view was made by in
    training (:data:`bimanual_bench.graphs.MIRRORINGS`: the mirror image by default). The scores are the softmax
    of the logits, computed without autograd in evaluation mode on ``device``, at most ``chunk`` frames per forward
    pass (memory only).
    """

    def __init__(
        self,
        model,
        *,
        window: int = WINDOW,
        context: Sequence[str] = (),
        features: str = "all",
        to_input: Callable[[GraphBatch], Any] | None = None,
        device: str = "cpu",
        chunk: int = 256,
        mirroring: str = MIRRORING,
    ) -> None:
        self.mirroring = check_mirroring(mirroring)
        if features not in FEATURE_MODES:
            raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
        if chunk < 1:
            raise ValueError(f"chunk must be at least 1 frame, got {chunk}")
        self.window = check_window(window)
        self.context = check_context(context)
        self.features = features
        self.include_boxes = features in BOX_FEATURE_MODES
        self.num_classes = class_count(self.context)
        self.to_input = graph_tensors if to_input is None else to_input
        self.device, self.chunk = device, chunk
        self.model = model.to(device).eval()

    def _scores(self, observations: Sequence) -> np.ndarray:
        batch = self.hand_graphs(observations)
        inputs = self.to_input(batch)
        if hasattr(inputs, "to"):
            inputs = inputs.to(self.device)
        with torch.no_grad():
            logits = self.model(inputs)
        if tuple(logits.shape) != (batch.num_graphs, NUM_ACTIONS):
            raise PredictionsError(
                f"{type(self.model).__name__} returned logits of shape {tuple(logits.shape)}, expected "
                f"[{batch.num_graphs}, {NUM_ACTIONS}] (one row per graph: both hands of {len(observations)} frames)"
            )
        scores = torch.softmax(logits.float(), dim=-1).cpu().numpy()
        return scores.reshape(len(observations), 2, NUM_ACTIONS)

    def act(self, observation, info: dict) -> np.ndarray:
        return self._scores([observation])[0]


__all__ = ["BothHandsAgent", "GraphTensors", "HandSamples", "TorchAgent", "graph_tensors"]
