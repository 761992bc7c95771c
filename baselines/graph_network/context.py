"""The graph network on scene graphs with context nodes (``table-node``, ``head-node``): their graphs and inputs.

Graphs with a table or head node use the extended 18-class vocabulary (:data:`bimanual_bench.graphs.NODE_CLASSES`);
:meth:`GraphInputs.from_batch` sizes its class one-hot at the paper's 16 classes. :func:`graph_inputs` is
``from_batch`` for every batch: unchanged for 16-class batches, and for 18-class ones the same symbolic encoding
(nodes as distinct class one-hots, edges as distinct bit patterns, the first step evaluated per distinct
*(pattern, receiver class, sender class)* triple) with an 18-wide one-hot. The dense route that ``from_batch`` offers
for non-symbolic nodes gives the same numbers but measured 7x slower per training batch (window 10, quick preset).

Hook wanted in ``model.py`` (being optimised elsewhere, not edited here): ``GraphInputs.from_batch`` sizing the
one-hot by ``getattr(batch, "num_classes", NODE_CLASSES)``; :func:`graph_inputs` then reduces to that call.
"""

from __future__ import annotations

import numpy as np
import torch

from .model import NODE_CLASSES, GraphInputs

_BIT = 1 << np.arange(16, dtype=np.int64)


def scene_graphs(dataset, config):
    """The dataset's scene-graph tables for ``config``: with its context nodes (built on first use), else the plain
    :attr:`~bimanual_bench.data.Dataset.scene_graphs`."""
    context = config.model.context
    return dataset.context_scene_graphs(context) if context else dataset.scene_graphs


_LOOKUP_LIMIT = 1 << 22


def _ids(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(distinct keys, index of each key among them)`` for non-negative int64 keys (a lookup table when small)."""
    if len(keys) and keys.max() < _LOOKUP_LIMIT:
        present = np.zeros(int(keys.max()) + 1, dtype=bool)
        present[keys] = True
        distinct = np.flatnonzero(present)
        lookup = np.zeros(len(present), dtype=np.int64)
        lookup[distinct] = np.arange(len(distinct))
        return distinct, lookup[keys]
    distinct, inverse = np.unique(keys, return_inverse=True)
    return distinct, inverse.reshape(-1)


def graph_inputs(batch, device: str | torch.device = "cpu", *, keep: np.ndarray | None = None) -> GraphInputs:
    """:meth:`GraphInputs.from_batch` for 16-class batches and for the 18-class batches of context-node graphs."""
    num_classes = int(getattr(batch, "num_classes", NODE_CLASSES))
    if num_classes == NODE_CLASSES or getattr(batch, "feature_mode", "all") == "centroids":
        return GraphInputs.from_batch(batch, device, keep=keep)
    nodes = np.asarray(batch.node_class, dtype=np.int64)
    bits = np.asarray(batch.edge_bits, dtype=np.int64)
    senders, receivers = np.asarray(batch.senders), np.asarray(batch.receivers)
    n_node, n_edge = np.asarray(batch.n_node), np.asarray(batch.n_edge)
    if keep is not None and not np.all(keep):
        keep = np.asarray(keep, dtype=bool)
        node_keep, edge_keep = np.repeat(keep, n_node), np.repeat(keep, n_edge)
        new_index = np.cumsum(node_keep) - 1
        nodes, bits = nodes[node_keep], bits[edge_keep]
        senders, receivers = new_index[senders[edge_keep]], new_index[receivers[edge_keep]]
        n_node, n_edge = n_node[keep], n_edge[keep]
    codes, edge_code = _ids(bits)
    types, node_type = _ids(nodes)
    node_types = np.zeros((len(types), num_classes), dtype=np.float32)
    node_types[np.arange(len(types)), types] = 1.0
    t = len(types)
    distinct, edge_triple = _ids((edge_code * t + node_type[receivers]) * t + node_type[senders])
    triples = np.stack([distinct // (t * t), (distinct // t) % t, distinct % t], axis=1)

    def tensor(a, dtype=torch.int64):
        return torch.from_numpy(np.ascontiguousarray(a)).to(device=device, dtype=dtype)

    graph_ids = np.arange(len(n_node))
    return GraphInputs(
        node_types=tensor(node_types, torch.float32),
        node_type=tensor(node_type),
        edge_codes=tensor(((codes[:, None] & _BIT) != 0).astype(np.float32), torch.float32),
        edge_code=tensor(edge_code),
        senders=tensor(senders),
        receivers=tensor(receivers),
        node_graph=tensor(np.repeat(graph_ids, n_node)),
        edge_graph=tensor(np.repeat(graph_ids, n_edge)),
        num_graphs=len(n_node),
        triples=tensor(triples),
        edge_triple=tensor(edge_triple),
        identity_types=False,
    )
