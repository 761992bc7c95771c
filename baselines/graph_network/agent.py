"""The trained graph network as an agent of :func:`bimanual_bench.evaluate` (frame by frame, with latency).

The environment's observation (with the :class:`~bimanual_bench.wrappers.TemporalWindow` the agent asks for via
``window``) is the windowed scene graph of the right hand; the left hand is scored on
:func:`bimanual_bench.env.mirror_observation` of it, as in the paper. Only the ``all``-relations models
(``reference``, ``no-temporal``) can run this way: the other feature modes are built by the benchmark's batch
builder, which :func:`baselines.graph_network.predict` uses.
"""

from __future__ import annotations

import numpy as np
import torch

from bimanual_bench.env import mirror_observation

from .config import ExperimentConfig
from .model import NUM_ACTIONS, GraphInputs

_BIT = 1 << np.arange(16, dtype=np.int64)


class _ObservationBatch:
    """Duck-types the parts of ``GraphBatch`` that :meth:`GraphInputs.from_batch` reads, for observations."""

    def __init__(self, observations) -> None:
        nodes, bits, senders, receivers, n_node, n_edge = [], [], [], [], [], []
        offset = 0
        for obs in observations:
            links = np.asarray(obs.edge_links, dtype=np.int64).reshape(-1, 2)
            nodes.append(np.asarray(obs.nodes, dtype=np.float32)[:, :16])
            bits.append((np.asarray(obs.edges) > 0).astype(np.int64) @ _BIT)
            senders.append(links[:, 0] + offset)
            receivers.append(links[:, 1] + offset)
            n_node.append(len(obs.nodes))
            n_edge.append(len(links))
            offset += len(obs.nodes)
        self._nodes = np.concatenate(nodes)
        self.node_class = self._nodes.argmax(axis=1)
        self.feature_mode = "all"
        self.edge_bits = np.concatenate(bits)
        self.senders, self.receivers = np.concatenate(senders), np.concatenate(receivers)
        self.n_node, self.n_edge = np.array(n_node), np.array(n_edge)
        self.num_graphs = len(n_node)

    def node_features(self) -> np.ndarray:
        return self._nodes


class GraphNetworkAgent:
    """Scores both hands of a frame: the graph for the right hand, the mirrored graph for the left."""

    def __init__(self, model, config: ExperimentConfig, device: str = "cpu") -> None:
        if config.model.features != "all":
            raise ValueError(
                f"the agent runs models on all relations; {config.model_name!r} uses features="
                f"{config.model.features!r} (use baselines.graph_network.predict instead)"
            )
        self.model = model.to(device).eval()
        self.window = config.model.window
        self.device = device

    @torch.no_grad()
    def act_batch(self, observations, infos) -> np.ndarray:
        views = [v for obs in observations for v in (obs, mirror_observation(obs))]
        batch = _ObservationBatch(views)
        scores = np.zeros((len(views), NUM_ACTIONS), dtype=np.float32)
        has_edges = batch.n_edge > 0
        if has_edges.any():
            inputs = GraphInputs.from_batch(batch, self.device, keep=has_edges)
            logits = self.model(inputs, steps_out="last")[-1]
            scores[has_edges] = torch.softmax(logits, -1).cpu().numpy()
        return scores.reshape(len(observations), 2, NUM_ACTIONS)

    def act(self, observation, info) -> np.ndarray:
        return self.act_batch([observation], [info])[0]
