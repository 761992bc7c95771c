"""The trained graph network as an agent of :func:`bimanual_bench.evaluate` (frame by frame, with latency).

The environment's observation (with the :class:`~bimanual_bench.wrappers.TemporalWindow` the agent asks for via
``window``) is the windowed scene graph of the right hand; the left hand is scored on
:func:`bimanual_bench.env.mirror_observation` of it, as in the paper. The ablations' feature modes are applied to
the observation by the benchmark's own rule (:func:`bimanual_bench.graphs.filter_edges`); ``centroids`` and ``sizes``
ask the environment for the boxes (``include_boxes``) and put their centroids or side lengths, in metres, on the
nodes (:func:`bimanual_bench.graphs.box_features`). A model trained
with context nodes (``table-node``, ``head-node``) asks the environment for the same nodes (``context``).
"""

from __future__ import annotations

import numpy as np
import torch

from bimanual_bench.env import mirror_observation
from bimanual_bench.graphs import (
    BOX_FEATURE_MODES,
    NUM_NODE_CLASSES,
    box_features,
    class_count,
    filter_edges,
    node_feature_size,
)

from .config import ExperimentConfig
from .fast import resolve_precision
from .model import NUM_ACTIONS, GraphInputs

_BIT = 1 << np.arange(16, dtype=np.int64)


class _ObservationBatch:
    """Duck-types the parts of ``GraphBatch`` that :meth:`GraphInputs.from_batch` reads, for observations."""

    def __init__(self, observations, features: str = "all", num_classes: int = NUM_NODE_CLASSES) -> None:
        nodes, bits, senders, receivers, n_node, n_edge = [], [], [], [], [], []
        offset = 0
        width = node_feature_size(features, num_classes)
        for obs in observations:
            links = np.asarray(obs.edge_links, dtype=np.int64).reshape(-1, 2)
            raw = np.asarray(obs.nodes, dtype=np.float32)
            node = np.zeros((len(raw), width), np.float32)
            if raw.shape[1] < num_classes:
                raise ValueError(
                    f"observation nodes are {raw.shape[1]} wide, the model needs a {num_classes}-class one-hot "
                    "(was the environment built with the model's context nodes?)"
                )
            node[:, :num_classes] = raw[:, :num_classes]
            if features in BOX_FEATURE_MODES:  # box (x0, x1, y0, y1, z0, z1) in metres, then its validity flag
                box, valid = raw[:, num_classes : num_classes + 6], raw[:, num_classes + 6] > 0
                node[valid, num_classes:] = box_features(box[valid], features, per_metre=1.0)
            nodes.append(node)
            bits.append((np.asarray(obs.edges) > 0).astype(np.int64) @ _BIT)
            senders.append(links[:, 0] + offset)
            receivers.append(links[:, 1] + offset)
            n_node.append(len(obs.nodes))
            n_edge.append(len(links))
            offset += len(obs.nodes)
        self._nodes = np.concatenate(nodes)
        self.node_class = self._nodes[:, :num_classes].argmax(axis=1)
        self.num_classes = num_classes
        self.feature_mode = features
        self.edge_bits = np.concatenate(bits)
        self.senders, self.receivers = np.concatenate(senders), np.concatenate(receivers)
        self.n_node, self.n_edge = np.array(n_node), np.array(n_edge)
        if features != "all":
            self.senders, self.receivers, self.edge_bits, self.n_edge = filter_edges(
                self.senders, self.receivers, self.edge_bits, self.n_edge, features
            )
        self.num_graphs = len(n_node)

    def node_features(self) -> np.ndarray:
        return self._nodes


class GraphNetworkAgent:
    """Scores both hands of a frame: the graph for the right hand, the mirrored graph for the left.

    Both hands go through the model as one batch of two graphs, on the split-weight pass (:mod:`.fast`) in
    ``precision`` (``"float32"``, ``"bfloat16"`` or ``"auto"``: bfloat16 where the CPU has bfloat16 matrix
    instructions), with the model's weights as they are when the agent is built; ``straightforward=True`` runs the
    literal transcription instead (for speed comparisons).
    """

    def __init__(
        self,
        model,
        config: ExperimentConfig,
        device: str = "cpu",
        *,
        precision: str = "float32",
        straightforward: bool = False,
    ) -> None:
        self.context = tuple(config.model.context)  # the runner builds the environment with these nodes
        self.num_classes = class_count(self.context)
        self.model = model.to(device).eval()
        self.window = config.model.window
        self.features = config.model.features
        self.include_boxes = self.features in BOX_FEATURE_MODES  # the runner then gives the environment's boxes
        self.device = device
        self.dtype = resolve_precision(precision)
        self.straightforward = straightforward
        self._inference = None if straightforward else self.model.inference(self.dtype)
        self.chunk = max(1, config.train.predict_batch // 2)  # frames per forward pass of act_batch (memory only)

    @torch.no_grad()
    def act_batch(self, observations, infos) -> np.ndarray:
        parts = [self._scores(observations[i : i + self.chunk]) for i in range(0, len(observations), self.chunk)]
        return np.concatenate(parts) if parts else np.zeros((0, 2, NUM_ACTIONS), dtype=np.float32)

    def _scores(self, observations) -> np.ndarray:
        views = [v for obs in observations for v in (obs, mirror_observation(obs))]
        batch = _ObservationBatch(views, self.features, self.num_classes)
        scores = np.zeros((len(views), NUM_ACTIONS), dtype=np.float32)
        has_edges = batch.n_edge > 0
        if has_edges.any():
            inputs = GraphInputs.from_batch(batch, self.device, keep=has_edges)
            logits = self.model(inputs, naive=True)[-1] if self.straightforward else self._inference(inputs)[-1]
            scores[has_edges] = torch.softmax(logits, -1).cpu().numpy()
        return scores.reshape(len(observations), 2, NUM_ACTIONS)

    def act(self, observation, info) -> np.ndarray:
        return self.act_batch([observation], [info])[0]
