"""The flat batch of many graphs (:class:`GraphBatch`) and its graphs as observations (:class:`GraphInstances`)."""

from __future__ import annotations

import operator
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .collate import GraphInstance, collate_instances, instance_nodes
from .context import NUM_NODE_CLASSES
from .edges import BOX_FEATURE_MODES, edge_multi_hot
from .ranges import concat_ranges, offsets


def box_features(boxes: np.ndarray, features: str, *, per_metre: float = 1000.0) -> np.ndarray:
    """The three node coordinates of a box feature mode from boxes ``(x0, x1, y0, y1, z0, z1)`` (``per_metre`` units
    to the metre: mm by default): the centroid (``centroids``) or the side lengths (``sizes``), in metres, float32
    ``[n, 3]``; zeros for a box with a NaN."""
    boxes = np.asarray(boxes).reshape(-1, 6)
    if features == "centroids":
        out = ((boxes[:, 0::2] + boxes[:, 1::2]) / 2).astype(np.float32)
    elif features == "sizes":
        out = (boxes[:, 1::2] - boxes[:, 0::2]).astype(np.float32)
    else:
        raise ValueError(f"feature mode {features!r} has no box features; those that do: {list(BOX_FEATURE_MODES)}")
    valid = np.isfinite(out).all(axis=1)
    return np.where(valid[:, None], out / np.float32(per_metre), np.float32(0.0))


def node_feature_size(features: str, num_classes: int = NUM_NODE_CLASSES) -> int:
    """Width of a node's features: the class one-hot, plus three box coordinates in a box feature mode."""
    return num_classes + (3 if features in BOX_FEATURE_MODES else 0)


@dataclass(frozen=True, eq=False)
class GraphBatch:
    """Many scene graphs as one flat structure.

    Graph ``g`` owns nodes ``node_offsets[g]:node_offsets[g+1]`` and edges ``edge_offsets[g]:edge_offsets[g+1]``;
    ``senders``/``receivers`` index the batch's nodes. Edge features are uint16 bit masks (bit ``r`` = relation
    ``r``, bit 15 = temporal); :meth:`edge_features` and :meth:`node_features` give the dense float inputs.

    Conversions: :meth:`select` (a sub-batch), :meth:`instance` / :meth:`instances` (graphs as the environment's
    observations) and :meth:`from_instances` (observations back into a batch). A batch made from observations
    carries what they carry; its ``node_instance``, ``node_age`` and ``node_source`` are -1 (unknown).
    """

    node_class: np.ndarray  # int8 [V], dataset object ids (after mirroring)
    node_centroid: np.ndarray  # float32 [V, 3], box centroid in mm (NaN where the box is NaN or unknown; mirrored)
    node_instance: np.ndarray  # int64 [V], global instance id (the same instance across a window's frames)
    node_age: np.ndarray  # int16 [V], 0 for the sample's current frame, k for k frames earlier
    node_source: np.ndarray  # int64 [V], row of the node in the source's per-instance arrays (SceneGraphs.boxes)
    edge_bits: np.ndarray  # uint16 [E]
    senders: np.ndarray  # int64 [E]
    receivers: np.ndarray  # int64 [E]
    node_offsets: np.ndarray  # int64 [B + 1]
    edge_offsets: np.ndarray  # int64 [B + 1]
    mirrored: np.ndarray  # bool [B]
    feature_mode: str = "all"
    num_classes: int = NUM_NODE_CLASSES  # width of the class one-hot: 16, or len(NODE_CLASSES) with context nodes
    node_box: np.ndarray | None = None  # float64 [V, 6], (x0, x1, y0, y1, z0, z1) mm; set in the box feature modes
    # (and by SceneGraphs.batch(..., boxes=True) and from_instances(..., include_boxes=True))

    @property
    def num_graphs(self) -> int:
        return len(self.node_offsets) - 1

    @cached_property  # the offsets never change (a batch is frozen): read on every conversion, computed once
    def n_node(self) -> np.ndarray:
        """Nodes per graph, int64 ``[B]``."""
        return np.diff(self.node_offsets)

    @cached_property
    def n_edge(self) -> np.ndarray:
        """Edges per graph, int64 ``[B]`` (a graph with none gets no prediction in the paper's protocol)."""
        return np.diff(self.edge_offsets)

    @property
    def node_box_valid(self) -> np.ndarray:
        """True where the node's box (hence its centroid) is finite."""
        return np.isfinite(self.node_centroid).all(axis=1)

    def node_graph(self) -> np.ndarray:
        """Graph index of every node, int64 ``[V]``."""
        return np.repeat(np.arange(self.num_graphs), self.n_node)

    def edge_graph(self) -> np.ndarray:
        """Graph index of every edge, int64 ``[E]``."""
        return np.repeat(np.arange(self.num_graphs), self.n_edge)

    @property
    def node_feature_size(self) -> int:
        return node_feature_size(self.feature_mode, self.num_classes)

    def node_features(self, dtype: np.dtype = np.float32) -> np.ndarray:
        """Dense node features: class one-hot ``[V, num_classes]`` (16, or 18 with context nodes), plus the
        centroid (``"centroids"``) or side lengths (``"sizes"``) of the box in metres (:func:`box_features`)."""
        v = len(self.node_class)
        out = np.zeros((v, self.node_feature_size), dtype=dtype)
        out[np.arange(v), self.node_class] = 1
        if self.feature_mode in BOX_FEATURE_MODES:
            if self.node_box is None:
                raise ValueError(f"a {self.feature_mode!r} batch needs node_box (the nodes' boxes)")
            out[:, self.num_classes :] = box_features(self.node_box, self.feature_mode)
        return out

    def edge_features(self, dtype: np.dtype = np.float32) -> np.ndarray:
        """Dense edge features: multi-hot ``[E, 16]`` over the 15 relations and the temporal bit."""
        return edge_multi_hot(self.edge_bits, dtype)

    # -- conversions ------------------------------------------------------------------------------------------------
    def select(self, mask: np.ndarray | Sequence[bool] | Sequence[int]) -> GraphBatch:
        """The sub-batch of the graphs where ``mask`` (bool ``[B]``) is true, or of the graphs it lists by index (in
        that order), re-indexed: nodes and edges renumbered from 0, ``senders``/``receivers`` into the new nodes.

        It equals the batch built from the selected samples directly (``SceneGraphs.batch`` of their frames), array
        by array; like PyG's ``Batch.index_select``.
        """
        index = self._graph_index(mask)
        if index.dtype == bool:  # a mask: boolean gathers (faster than index gathers), in the batch's order
            node_src, edge_src = np.repeat(index, self.n_node), np.repeat(index, self.n_edge)
            new_node = np.cumsum(node_src) - 1  # new index of each kept node
            senders, receivers = new_node[self.senders[edge_src]], new_node[self.receivers[edge_src]]
        else:
            node_src = concat_ranges(self.node_offsets[index], self.n_node[index])
            edge_src = concat_ranges(self.edge_offsets[index], self.n_edge[index])
            shift = np.repeat(offsets(self.n_node[index])[:-1] - self.node_offsets[index], self.n_edge[index])
            senders, receivers = self.senders[edge_src] + shift, self.receivers[edge_src] + shift
        return replace(
            self,
            node_class=self.node_class[node_src],
            node_centroid=self.node_centroid[node_src],
            node_instance=self.node_instance[node_src],
            node_age=self.node_age[node_src],
            node_source=self.node_source[node_src],
            edge_bits=self.edge_bits[edge_src],
            senders=senders,
            receivers=receivers,
            node_offsets=offsets(self.n_node[index]),
            edge_offsets=offsets(self.n_edge[index]),
            mirrored=self.mirrored[index],
            node_box=None if self.node_box is None else self.node_box[node_src],
        )

    def _graph_index(self, mask) -> np.ndarray:
        """A bool mask ``[B]`` as it is, or graph indices as int64; errors say what was expected."""
        sel = np.asarray(mask)
        if sel.dtype == bool:
            if sel.shape != (self.num_graphs,):
                raise ValueError(
                    f"select: a bool mask needs one flag per graph ({self.num_graphs}), got shape {sel.shape}"
                )
            return sel
        if sel.size == 0:
            return np.zeros(0, dtype=np.int64)
        if sel.ndim != 1 or not np.issubdtype(sel.dtype, np.integer):
            raise TypeError(f"select: expected a bool mask or 1-D graph indices, got {sel.dtype} of shape {sel.shape}")
        if sel.min() < 0 or sel.max() >= self.num_graphs:
            raise IndexError(f"select: graph index out of range 0..{self.num_graphs - 1}")
        return sel.astype(np.int64, copy=False)

    def instance(self, i: int, *, include_boxes: bool = False) -> GraphInstance:
        """Graph ``i`` as the observation the environment yields for it (:data:`GraphInstance`: fresh arrays).

        Nodes carry the class one-hot (with ``include_boxes`` also the box in metres and its validity flag: the
        batch needs ``node_box``); edges are the batch's edges as they are (its feature mode's, mirrored if it is).
        """
        b = self.num_graphs
        i = operator.index(i)
        if not -b <= i < b:
            raise IndexError(f"graph {i} out of range: the batch has {b} graphs")
        i %= b
        n0, n1 = int(self.node_offsets[i]), int(self.node_offsets[i + 1])
        e0, e1 = int(self.edge_offsets[i]), int(self.edge_offsets[i + 1])
        box = None if self.node_box is None else self.node_box[n0:n1]
        return GraphInstance(
            instance_nodes(self.node_class[n0:n1], box, self.num_classes, include_boxes),
            edge_multi_hot(self.edge_bits[e0:e1]),
            np.stack([self.senders[e0:e1], self.receivers[e0:e1]], axis=1) - n0,
        )

    def instances(self, *, include_boxes: bool = False) -> GraphInstances:
        """Every graph as :meth:`instance` gives it, encoded once for the whole batch (indexing then only slices)."""
        return GraphInstances(self, include_boxes=include_boxes)

    @classmethod
    def from_instances(
        cls,
        observations: Iterable[GraphInstance],
        *,
        features: str = "all",
        num_classes: int = NUM_NODE_CLASSES,
        include_boxes: bool = False,
        mirrored: bool | Sequence[bool] | np.ndarray = False,
    ) -> GraphBatch:
        """Stack observations (:data:`GraphInstance`, e.g. the environment's) into one flat batch.

        ``num_classes`` and ``include_boxes`` say how the observations' nodes are laid out (as the environment was
        made: ``class_count(context)``, ``include_boxes``); ``features`` applies that feature mode's edge rule
        (:func:`filter_edges`; the box modes need the boxes); ``mirrored`` (one flag or one per observation) records
        which observations are mirror images (the left hand's view); it changes nothing in them. Observations carry
        classes, edges and boxes; the instance ids, ages and source rows are -1, the centroids NaN without boxes.
        ``from_instances([b.instance(i) ...], ...)`` gives ``b`` back on everything an observation carries.
        """
        return cls(
            **collate_instances(
                observations, features=features, num_classes=num_classes, include_boxes=include_boxes, mirrored=mirrored
            )
        )


class GraphInstances(Sequence):
    """Every graph of a :class:`GraphBatch` as an observation (:meth:`GraphBatch.instance`), encoded once.

    The environment's per-step path: node features are dense float32 from the start; edge features are kept as 0/1
    bytes (a quarter of the memory traffic) and widened to float32 per item, which also gives the item its own array.
    Every item is fresh arrays (users keep observations, so they must not share memory).
    """

    def __init__(self, batch: GraphBatch, *, include_boxes: bool = False) -> None:
        self.batch = batch
        self.nodes = instance_nodes(batch.node_class, batch.node_box, batch.num_classes, include_boxes)
        self.edge_flags = edge_multi_hot(batch.edge_bits, np.uint8)
        self.links = np.stack([batch.senders, batch.receivers], axis=1)
        self._node_offsets = batch.node_offsets.tolist()  # Python ints: the per-item slicing is the hot path
        self._edge_offsets = batch.edge_offsets.tolist()

    def __len__(self) -> int:
        return len(self._node_offsets) - 1

    def __getitem__(self, i: int) -> GraphInstance:
        n = len(self._node_offsets) - 1
        if not 0 <= i < n:
            if not -n <= i < 0:
                raise IndexError(f"graph {i} out of range: the batch has {n} graphs")
            i += n
        n0, n1 = self._node_offsets[i], self._node_offsets[i + 1]
        e0, e1 = self._edge_offsets[i], self._edge_offsets[i + 1]
        return GraphInstance(
            self.nodes[n0:n1].copy(), self.edge_flags[e0:e1].astype(np.float32), self.links[e0:e1] - n0
        )
