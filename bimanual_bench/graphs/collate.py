"""The environment's observations (:data:`GraphInstance`): their layout, and observations collated into a batch.

:func:`instance_nodes` encodes nodes as an observation carries them (a batch's graph as the environment yields it);
:func:`collate_instances` checks observations and stacks them into the flat arrays of a
:class:`~bimanual_bench.graphs.GraphBatch` (:meth:`GraphBatch.from_instances`), as PyG's ``collate`` does for its
``Batch``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from .. import vocab
from .context import NUM_NODE_CLASSES
from .edges import BOX_FEATURE_MODES, FEATURE_MODES, as_bits, filter_edges, pack_edges
from .ranges import offsets

GraphInstance = spaces.GraphInstance
"""One graph as the environment yields it (Gymnasium's ``GraphInstance`` named tuple), :meth:`GraphBatch.instance`:

- ``nodes`` float32 ``[n, C]``: the class one-hot (``C = num_classes``: 16, or 18 with context nodes); with boxes
  (``include_boxes``) :data:`INSTANCE_BOX_FEATURES` more columns: the box ``(x0, x1, y0, y1, z0, z1)`` in metres,
  then 1 where it is finite (all seven 0 where it is not);
- ``edges`` float32 ``[e, 16]``: the multi-hot of the edge's bit mask (:func:`edge_multi_hot`);
- ``edge_links`` int64 ``[e, 2]``: (subject, object) node indices within the graph.
"""
INSTANCE_BOX_FEATURES: int = 7
"""Box columns of an observation's nodes with ``include_boxes``: the six coordinates in metres and a validity flag."""


def instance_nodes(
    node_class: np.ndarray, node_box: np.ndarray | None, num_classes: int, include_boxes: bool
) -> np.ndarray:
    """The observation's node features (:data:`GraphInstance`) of nodes of these classes and boxes (mm)."""
    v = len(node_class)
    out = np.zeros((v, num_classes + (INSTANCE_BOX_FEATURES if include_boxes else 0)), np.float32)
    out[np.arange(v), node_class] = 1
    if include_boxes:
        if node_box is None:
            raise ValueError("observations with boxes need the batch's node_box (SceneGraphs.batch(..., boxes=True))")
        valid = np.isfinite(node_box).all(axis=1)
        out[valid, num_classes : num_classes + 6] = node_box[valid] / 1000.0
        out[valid, num_classes + 6] = 1.0
    return out


def _edge_bits(obs: Sequence[GraphInstance], width: int, num_classes: int, include_boxes: bool):
    """Check each observation's arrays against the layout; its nodes and edges per observation, and the edges' bit
    masks. Edges are packed observation by observation, keeping only their compact bit masks: concatenating the dense
    edge features of a whole batch first costs more in memory traffic than the per-observation calls."""
    bit_parts, n_node, n_edge = [], [], []
    for i, o in enumerate(obs):
        nodes, edges, links = o.nodes, o.edges, o.edge_links
        if nodes.ndim != 2 or nodes.shape[1] != width:
            raise ValueError(
                f"observation {i}: nodes of shape {nodes.shape}, expected [n, {width}] (the {num_classes}-class "
                f"one-hot{' and the box columns' if include_boxes else ''}; was the environment made with the "
                "same context nodes and include_boxes?)"
            )
        n, e = len(nodes), len(links)
        if edges.shape != (e, vocab.NUM_EDGE_FEATURES) or links.shape != (e, 2):
            raise ValueError(
                f"observation {i}: edges {edges.shape} and edge_links {links.shape}, expected "
                f"[e, {vocab.NUM_EDGE_FEATURES}] and [e, 2]"
            )
        if e and (links.min() < 0 or links.max() >= n):
            k = int(np.flatnonzero(((links < 0) | (links >= n)).any(axis=1))[0])
            raise ValueError(f"observation {i}: edge_links {links[k].tolist()} outside its {n} nodes")
        bit_parts.append(pack_edges(edges))
        n_node.append(n)
        n_edge.append(e)
    bits = as_bits(np.concatenate(bit_parts)) if obs else np.zeros(0, np.uint16)
    return np.array(n_node, dtype=np.int64), np.array(n_edge, dtype=np.int64), bits


def _node_classes(nodes: np.ndarray, num_classes: int, node_offsets: np.ndarray) -> np.ndarray:
    """The class id of every node's one-hot; ``ValueError`` naming the observation and node of a row that is not
    one (a one-hot row: its largest entry is 1 and it is the row's only non-zero entry)."""
    v = len(nodes)
    onehot = nodes[:, :num_classes]
    node_class = onehot.argmax(axis=1).astype(np.int8) if v else np.zeros(0, np.int8)
    row_max_one = onehot.max(axis=1, initial=0) == 1
    if np.count_nonzero(onehot) != v or np.count_nonzero(row_max_one) != v:
        k = int(np.flatnonzero((np.count_nonzero(onehot, axis=1) != 1) | ~row_max_one)[0])
        g = int(np.searchsorted(node_offsets, k, side="right") - 1)
        raise ValueError(f"observation {g}, node {k - node_offsets[g]}: not a {num_classes}-class one-hot")
    return node_class


def _mirrored_flags(mirrored: bool | Sequence[bool] | np.ndarray, count: int) -> np.ndarray:
    if isinstance(mirrored, bool | np.bool_):
        return np.full(count, mirrored, dtype=bool)
    flags = np.asarray(mirrored, dtype=bool)
    if flags.shape != (count,):
        raise ValueError(f"mirrored: one flag, or one per observation ({count}); got shape {flags.shape}")
    return flags


def _node_boxes(nodes: np.ndarray, num_classes: int, include_boxes: bool) -> tuple[np.ndarray | None, np.ndarray]:
    """The nodes' boxes in mm (None without boxes; NaN where the validity flag is 0) and their centroids (NaN)."""
    v = len(nodes)
    if not include_boxes:
        return None, np.full((v, 3), np.nan, dtype=np.float32)
    box = nodes[:, num_classes:]
    valid = box[:, 6] > 0
    node_box = np.full((v, 6), np.nan)
    node_box[valid] = box[valid, :6].astype(np.float64) * 1000.0
    return node_box, ((node_box[:, 0::2] + node_box[:, 1::2]) / 2).astype(np.float32)


def collate_instances(
    observations: Iterable[GraphInstance],
    *,
    features: str = "all",
    num_classes: int = NUM_NODE_CLASSES,
    include_boxes: bool = False,
    mirrored: bool | Sequence[bool] | np.ndarray = False,
) -> dict[str, Any]:
    """The fields of the :class:`~bimanual_bench.graphs.GraphBatch` of these observations (its
    :meth:`~bimanual_bench.graphs.GraphBatch.from_instances`, which documents the arguments): each observation
    checked against the layout, their nodes and edges concatenated, ``features``' edge rule applied."""
    if features not in FEATURE_MODES:
        raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
    if features in BOX_FEATURE_MODES and not include_boxes:
        raise ValueError(f"a {features!r} batch needs the observations' boxes: include_boxes=True")
    obs = observations if isinstance(observations, list) else list(observations)
    width = num_classes + (INSTANCE_BOX_FEATURES if include_boxes else 0)
    n_node, n_edge, bits = _edge_bits(obs, width, num_classes, include_boxes)
    node_offsets, edge_offsets = offsets(n_node), offsets(n_edge)
    if obs:
        nodes = np.concatenate([o.nodes for o in obs])
        links = np.concatenate([o.edge_links for o in obs]).astype(np.int64, copy=False)
    else:
        nodes, links = np.zeros((0, width), np.float32), np.zeros((0, 2), np.int64)
    node_class = _node_classes(nodes, num_classes, node_offsets)
    shift = np.repeat(node_offsets[:-1], n_edge)
    senders, receivers = links[:, 0] + shift, links[:, 1] + shift
    if features != "all":
        senders, receivers, bits, n_edge = filter_edges(senders, receivers, bits, n_edge, features)
        edge_offsets = offsets(n_edge)
    node_box, centroid = _node_boxes(nodes, num_classes, include_boxes)
    unknown = np.full(len(nodes), -1, dtype=np.int64)
    return {
        "node_class": node_class,
        "node_centroid": centroid,
        "node_instance": unknown,
        "node_age": unknown.astype(np.int16),
        "node_source": unknown.copy(),
        "edge_bits": bits,
        "senders": senders,
        "receivers": receivers,
        "node_offsets": node_offsets,
        "edge_offsets": edge_offsets,
        "mirrored": _mirrored_flags(mirrored, len(obs)),
        "feature_mode": features,
        "num_classes": num_classes,
        "node_box": node_box,
    }
