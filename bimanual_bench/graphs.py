"""Scene graphs: the classifier's input, built as one flat batch of many graphs.

The paper's scene graph of a frame has one node per tracked instance (in the frame's list order, feature one-hot over
the 16 classes) and one directed edge *subject → object* per ordered pair with at least one relation (feature
multi-hot over 16: the 15 relations and the temporal bit). For a hand's sample at frame ``t`` the graphs of frames
``t - window + 1 .. t`` (fewer at a recording's start) form one disjoint-union graph, oldest frame first; *temporal
edges* link each node of frame ``k`` to the node of the same instance in frame ``k - 1`` (directed current → past,
feature: the temporal bit only). Spatial and temporal edges are mutually exclusive.

Mirroring gives the left hand's view as a true mirror image (:data:`MIRRORING`, ``"mirror-image"``): the scene is
reflected in the plane ``x = 0`` of the frame the relations are computed in (the dataset's camera frame after the
tilt correction: +x image-right, +y up, +z toward the camera; the tilt is a rotation about x, so x is the camera's own
lateral axis and the plane ``x = 0`` holds the optical axis, in front of the subject's body). That reflection is what
turns the subject's left hand into a right hand: the LeftHand/RightHand one-hots swap, every box's lateral interval
``(x0, x1)`` becomes ``(-x1, -x0)`` (:func:`mirror_boxes`; y and z, hence the box's side lengths, unchanged), and
the relation rules, whose only lateral asymmetry is *left of* ``s.x1 < o.x0`` / *right of* ``s.x0 > o.x1``, give
exactly the relations with *left of*/*right of* swapped (:func:`mirror_bits`), so the stored relations are swapped
rather than recomputed. ``mirroring="lateral-bits"`` is v1's rule, kept so v1's entries can be reproduced: one-hots
and bits swap, boxes stay where they are (not a mirror image once boxes are on the nodes: the ``centroids`` mode,
observations with boxes, context nodes' boxes). With symbolic features only (``all``, ``contact``) both rules give
the same graphs.

Context nodes (off by default; the paper's future work): ``SceneGraphs(..., context=("table", "head"))`` adds to
every frame, after its tracked instances, one node per named context object — the *table* (class 16) and the
subject's *head* (class 17) of :data:`NODE_CLASSES` — with the recording's static box (the caller supplies the
boxes, e.g. :func:`bimanual_bench.scene_context.context_provider`). Their edges are the relation engine's
(:func:`bimanual_bench.perception.relations.compute_relation_bits`, ``mode="kit"`` like the dataset's files, a
static box being its own past box), and they get temporal edges like any instance. Any context node switches the
node one-hot to the extended 18-class vocabulary (the table-only graph has an all-zero head column), so class id
and one-hot column stay the same thing; with no context the graphs, their arrays and their 16-wide features are
exactly the paper's. Mirroring treats context nodes like objects: class unchanged, box mirrored (not under
``"lateral-bits"``), *left of*/*right of* bits of their edges swapped.

Feature modes (the paper's ablations), one rule for all of them: a mode keeps a subset of the 16 edge bits, and an
edge exists iff it keeps at least one bit (as in the full graph, where an edge exists iff a relation holds).

- ``"all"``: every relation (the reference model).
- ``"contact"``: only the *contact* bit of spatial edges; temporal edges stay.
- ``"centroids"``: no spatial relations at all (only temporal edges); nodes carry the instance's 3D box centroid
  (in metres, after the 16 class one-hots; an instance whose box is NaN gets a zero centroid, and
  :attr:`GraphBatch.node_box_valid` says which).
- ``"sizes"``: the variant of the paper's released code that produced its Table II *centroids* number: only
  temporal edges, and nodes carry the box's three side lengths ``(x1 - x0, y1 - y0, z1 - z0)`` in metres (zero
  where the box is NaN) instead of its centroid.
- single frame (the *no temporal* ablation) is ``window=1`` with any mode.

A batch is one flat structure like Graph Nets' ``GraphsTuple`` or PyG's ``Batch``: concatenated nodes and edges,
``senders``/``receivers`` indexing the batch's nodes, and per-graph offsets. :class:`SceneGraphs` precomputes the
per-frame edge tables of whole recordings once, so cutting a batch of windows is a few vectorised gathers. Like PyG's
``Batch``, :class:`GraphBatch` owns its conversions: :meth:`~GraphBatch.select` (a sub-batch),
:meth:`~GraphBatch.instance` (one graph as the environment's observation, :data:`GraphInstance`) and
:meth:`~GraphBatch.from_instances` (observations stacked back into one batch), so the environment, the agents and the
models share one encoding. The bit layout of edges and the mirror table are :mod:`bimanual_bench.vocab`'s.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from gymnasium import spaces

from . import vocab
from .recording import Recording

FEATURE_MODES: tuple[str, ...] = ("all", "contact", "centroids", "sizes")
BOX_FEATURE_MODES: tuple[str, ...] = ("centroids", "sizes")
"""The modes whose nodes carry three box coordinates after the class one-hot (:func:`box_features`)."""

TEMPORAL_BIT = np.uint16(vocab.TEMPORAL_BIT)
_CONTACT_BIT = np.uint16(vocab.EDGE_BIT[vocab.RELATION_ID["contact"]])
_KEEP_BITS = {
    "all": np.uint16(vocab.RELATION_BITS | vocab.TEMPORAL_BIT),
    "contact": np.uint16(_CONTACT_BIT | TEMPORAL_BIT),
    "centroids": TEMPORAL_BIT,
    "sizes": TEMPORAL_BIT,
}
_MIRROR_EDGE_MOVES = tuple((r, m) for r, m in enumerate(vocab.MIRROR_EDGE) if r != m)  # (bit, bit it becomes)
_MIRROR_EDGE_KEEP = np.uint16(sum(vocab.EDGE_BIT) & ~sum(vocab.EDGE_BIT[r] for r, _ in _MIRROR_EDGE_MOVES))
NUM_NODE_CLASSES: int = len(vocab.OBJECTS)
"""16: the dataset's classes, the width of the paper's node one-hot."""

CONTEXT_NODES: tuple[str, ...] = ("table", "head")
"""The optional context nodes, in the order they follow a frame's instances."""
NODE_CLASSES: tuple[str, ...] = (*vocab.OBJECTS, *CONTEXT_NODES)
"""The extended class vocabulary of graphs with context nodes: the 16 dataset classes, then table (16), head (17)."""
CONTEXT_CLASS: dict[str, int] = {name: NUM_NODE_CLASSES + i for i, name in enumerate(CONTEXT_NODES)}
_MIRROR_CLASS = np.array([*vocab.MIRROR_OBJECT, *CONTEXT_CLASS.values()], dtype=np.int8)  # context classes stay
ContextBoxes = Callable[[Recording], Mapping[str, np.ndarray]]
"""Gives a recording's static context boxes by name (``(x0, x1, y0, y1, z0, z1)`` mm; NaN = unknown)."""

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


MIRRORINGS: tuple[str, ...] = ("mirror-image", "lateral-bits")
"""The mirroring rules: ``"mirror-image"`` (the default: boxes reflected too) and ``"lateral-bits"`` (v1's: one-hots
and *left of*/*right of* bits only); see the module docstring."""
MIRRORING: str = "mirror-image"
"""The default mirroring rule."""
LEGACY_MIRRORING: str = "lateral-bits"
"""v1's mirroring rule (what a record without a ``mirroring`` field used)."""
LATERAL_AXIS: int = 0
"""The axis the mirror negates: x, the camera's lateral axis (box columns ``x0, x1`` = 0, 1; centroid column 0)."""
_LATERAL_FLIP = np.array([-1.0, 1.0, 1.0], dtype=np.float32)  # a centroid's (x, y, z) in the mirror image


def check_mirroring(mirroring: str) -> str:
    """``mirroring`` if it is one of :data:`MIRRORINGS`; ``ValueError`` naming the field otherwise."""
    if mirroring not in MIRRORINGS:
        raise ValueError(f"unknown mirroring {mirroring!r}; expected one of {list(MIRRORINGS)}")
    return mirroring


def mirror_boxes(boxes: np.ndarray) -> np.ndarray:
    """Boxes ``[..., 6]`` ``(x0, x1, y0, y1, z0, z1)`` (any unit) in the mirror image: ``(-x1, -x0, y0, y1, z0, z1)``.

    The reflection ``x -> -x`` of the relations' frame (:data:`LATERAL_AXIS`; see the module docstring): the lateral
    interval flips and keeps ``x0 <= x1``, side lengths are unchanged, NaN stays NaN. Exact in floating point, and
    its own inverse. The one rule every mirror of boxes uses (the graphs, the environment's observations).
    """
    boxes = np.asarray(boxes)
    if boxes.shape[-1:] != (6,):
        raise ValueError(f"boxes: expected [..., 6] (x0, x1, y0, y1, z0, z1), got shape {boxes.shape}")
    out = boxes.copy()
    out[..., 0] = -boxes[..., 1]
    out[..., 1] = -boxes[..., 0]
    return out


def mirror_classes(class_ids: np.ndarray) -> np.ndarray:
    """Swap the LeftHand and RightHand class ids (:data:`vocab.MIRROR_OBJECT`); every other class (context classes
    included) is unchanged."""
    class_ids = np.asarray(class_ids)
    return _MIRROR_CLASS.take(class_ids).astype(class_ids.dtype, copy=False)


def class_count(context: Sequence[str]) -> int:
    """Width of the class one-hot of graphs with these context nodes: 16 (the paper's) without any, else all of
    :data:`NODE_CLASSES` (one vocabulary for every context choice, so a class id means the same thing in each)."""
    return len(NODE_CLASSES) if context else NUM_NODE_CLASSES


def check_context(context: Sequence[str] | str) -> tuple[str, ...]:
    """Context node names in canonical order (:data:`CONTEXT_NODES`); ``ValueError`` on an unknown or repeated name."""
    names = (context,) if isinstance(context, str) else tuple(context)
    for name in names:
        if name not in CONTEXT_NODES:
            raise ValueError(f"unknown context node {name!r}; expected some of {list(CONTEXT_NODES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"context nodes repeated: {list(names)}")
    return tuple(n for n in CONTEXT_NODES if n in names)


def add_context_nodes(
    recording: Recording, boxes: Mapping[str, np.ndarray], context: Sequence[str] = CONTEXT_NODES
) -> Recording:
    """The recording with the static context objects ``context`` appended to every frame as extra instances.

    Each context object is one more instance (named after it, class :data:`CONTEXT_CLASS`) after the frame's own
    instances, with box and past box ``boxes[name]`` in every frame. The relation masks of the original pairs are
    kept as they are (read from the files for real data); those of pairs with a context object come from the
    relation engine in ``kit`` mode, evaluated with the context object at the higher index (as it is in the frame).
    A pair's relations depend only on its two boxes and their order, so evaluating the (instance, context) pairs on
    their own gives what the engine gives for the whole extended frame.
    """
    from .perception.relations import compute_relation_bits

    context = check_context(context)
    k = len(context)
    if k == 0:
        return recording
    ctx = np.empty((k, 6), dtype=np.float64)
    for c, name in enumerate(context):
        if name not in boxes:
            raise ValueError(f"{recording.key}: no {name!r} box given for the context nodes")
        box = np.asarray(boxes[name], dtype=np.float64)
        if box.shape != (6,):
            raise ValueError(f"{recording.key}: {name!r} box must be (x0, x1, y0, y1, z0, z1), got shape {box.shape}")
        ctx[c] = box
    counts = recording.counts
    t_frames, m = recording.num_frames, len(recording.class_ids)
    new_counts = counts + k
    new_offsets = np.zeros(t_frames + 1, dtype=np.int64)
    np.cumsum(new_counts, out=new_offsets[1:])
    node_frame = np.repeat(np.arange(t_frames), counts)
    local = np.arange(m) - recording.frame_offsets[node_frame]
    own_rows = new_offsets[node_frame] + local  # where the original instances go
    ctx_rows = new_offsets[:-1, None] + counts[:, None] + np.arange(k)[None, :]  # [T, k]

    def spread(values: np.ndarray, fill: np.ndarray) -> np.ndarray:
        out = np.empty((int(new_offsets[-1]), *values.shape[1:]), dtype=values.dtype)
        out[own_rows] = values
        out[ctx_rows.ravel()] = np.broadcast_to(fill, (t_frames, k, *values.shape[1:])).reshape(-1, *values.shape[1:])
        return out

    base = len(recording.instance_names)
    class_ids = spread(recording.class_ids, np.array([CONTEXT_CLASS[n] for n in context], dtype=np.int8))
    instance_ids = spread(recording.instance_ids, np.arange(base, base + k, dtype=recording.instance_ids.dtype))
    boxes_out = spread(recording.boxes, ctx)
    past_out = spread(recording.past_boxes, ctx)

    # relations: per instance a mini-frame [instance, ctx_1 .. ctx_k] (the instance at the lower index, as in the
    # extended frame); the context-context pairs once, from a frame of the context objects alone
    mini = np.concatenate([recording.boxes[:, None], np.broadcast_to(ctx, (m, k, 6))], axis=1)
    mini_past = np.concatenate([recording.past_boxes[:, None], np.broadcast_to(ctx, (m, k, 6))], axis=1)
    bits = compute_relation_bits(mini, mini_past, mode="kit") if m else np.zeros((0, k + 1, k + 1), np.uint16)
    ctx_bits = compute_relation_bits(ctx, ctx, mode="kit")  # [k, k]
    new_pairs = np.zeros(int((new_counts**2).sum()), dtype=np.uint16)
    pair_start = np.zeros(t_frames + 1, dtype=np.int64)
    np.cumsum(new_counts**2, out=pair_start[1:])
    old_start = recording.pair_offsets
    pair_frame = np.repeat(np.arange(t_frames), counts**2)
    p_local = np.arange(len(recording.relations)) - old_start[pair_frame]
    n_old, n_new = counts[pair_frame], new_counts[pair_frame]
    new_pairs[pair_start[pair_frame] + (p_local // n_old) * n_new + p_local % n_old] = recording.relations
    n_row = new_counts[node_frame]
    for c in range(k):
        col = counts[node_frame] + c
        new_pairs[pair_start[node_frame] + local * n_row + col] = bits[:, 0, c + 1]  # instance -> context
        new_pairs[pair_start[node_frame] + col * n_row + local] = bits[:, c + 1, 0]  # context -> instance
        for d in range(k):
            if c != d:
                rows = counts + c
                new_pairs[pair_start[:-1] + rows * new_counts + counts + d] = ctx_bits[c, d]

    return replace(
        recording,
        frame_offsets=new_offsets,
        class_ids=class_ids,
        instance_ids=instance_ids,
        instance_names=(*recording.instance_names, *context),
        boxes=boxes_out,
        past_boxes=past_out,
        certainties=spread(recording.certainties, np.ones(k)),
        detector_class=spread(recording.detector_class, np.full(k, -1, dtype=recording.detector_class.dtype)),
        colours=spread(recording.colours, np.zeros((k, 3), dtype=recording.colours.dtype)),
        relations=new_pairs,
    )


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


def filter_edges(
    senders: np.ndarray, receivers: np.ndarray, bits: np.ndarray, per_graph: np.ndarray, features: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The edges of feature mode ``features`` from all-relation edges (flat over graphs of ``per_graph`` edges each).

    The rule of the ablations: each edge keeps only its mode's bits (``contact``: contact and temporal;
    ``centroids``, ``sizes``: temporal), and an edge exists iff some bit is left. Returns the kept edges and the new
    counts.
    """
    if features not in _KEEP_BITS:
        raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
    bits = np.asarray(bits) & _KEEP_BITS[features]
    keep = bits != 0
    edge_graph = np.repeat(np.arange(len(per_graph)), per_graph)
    counts = np.bincount(edge_graph[keep], minlength=len(per_graph)).astype(np.int64)
    return np.asarray(senders)[keep], np.asarray(receivers)[keep], bits[keep], counts


def mirror_bits(bits: np.ndarray) -> np.ndarray:
    """Swap the *left of* and *right of* bits of uint16 edge bit masks (:data:`vocab.MIRROR_EDGE`); every other bit
    is unchanged."""
    bits = np.asarray(bits, dtype=np.uint16)
    out = bits & _MIRROR_EDGE_KEEP
    for r, m in _MIRROR_EDGE_MOVES:
        out |= ((bits >> np.uint16(r)) & np.uint16(1)) << np.uint16(m)
    return out


def edge_multi_hot(bits: np.ndarray, dtype: np.dtype = np.float32) -> np.ndarray:
    """Dense edge features ``[E, 16]`` of uint16 bit masks: column ``r`` is bit ``r`` (:data:`vocab.EDGE_BIT`)."""
    # 16 features = the mask's 2 bytes, low byte first: one flat unpacking (much faster than a per-row one)
    masks = np.ascontiguousarray(bits, dtype="<u2").reshape(-1).view(np.uint8)
    flags = np.unpackbits(masks, bitorder="little").reshape(-1, vocab.NUM_EDGE_FEATURES)
    return flags if np.dtype(dtype) == np.uint8 else flags.astype(dtype)


def edge_bits_of(edges: np.ndarray) -> np.ndarray:
    """The uint16 bit masks of dense edge features ``[E, 16]`` (bit ``r`` set where column ``r`` is positive): the
    inverse of :func:`edge_multi_hot`."""
    edges = np.asarray(edges)
    if edges.ndim != 2 or edges.shape[1] != vocab.NUM_EDGE_FEATURES:
        raise ValueError(f"edge features must be [E, {vocab.NUM_EDGE_FEATURES}], got shape {edges.shape}")
    return _as_bits(_pack_edges(edges))


def _pack_edges(edges: np.ndarray) -> np.ndarray:
    """The bytes of the bit masks of dense edge features ``[E, 16]``: packed flat, each row's 16 flags are its two
    bytes, low byte first (much faster than packing row by row)."""
    return np.packbits(edges > 0, bitorder="little")


def _as_bits(packed: np.ndarray) -> np.ndarray:
    return packed.view("<u2").astype(np.uint16, copy=False)


def _instance_nodes(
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


def _concat_ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Indices ``starts[0] .. starts[0]+lengths[0]-1, starts[1] ..`` concatenated, without a Python loop."""
    lengths = lengths.astype(np.int64, copy=False)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ends = np.cumsum(lengths)
    shift = np.repeat(starts.astype(np.int64, copy=False) - (ends - lengths), lengths)
    return np.arange(total, dtype=np.int64) + shift


def _offsets(counts: np.ndarray) -> np.ndarray:
    out = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=out[1:])
    return out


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
            node_src = _concat_ranges(self.node_offsets[index], self.n_node[index])
            edge_src = _concat_ranges(self.edge_offsets[index], self.n_edge[index])
            shift = np.repeat(_offsets(self.n_node[index])[:-1] - self.node_offsets[index], self.n_edge[index])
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
            node_offsets=_offsets(self.n_node[index]),
            edge_offsets=_offsets(self.n_edge[index]),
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
            _instance_nodes(self.node_class[n0:n1], box, self.num_classes, include_boxes),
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
        if features not in FEATURE_MODES:
            raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
        if features in BOX_FEATURE_MODES and not include_boxes:
            raise ValueError(f"a {features!r} batch needs the observations' boxes: include_boxes=True")
        obs = observations if isinstance(observations, list) else list(observations)
        width = num_classes + (INSTANCE_BOX_FEATURES if include_boxes else 0)
        # Edges observation by observation, keeping only their compact bit masks: concatenating the dense edge
        # features of a whole batch first costs more in memory traffic than the per-observation calls.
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
            bit_parts.append(_pack_edges(edges))
            n_node.append(n)
            n_edge.append(e)
        n_node, n_edge = np.array(n_node, dtype=np.int64), np.array(n_edge, dtype=np.int64)
        node_offsets, edge_offsets = _offsets(n_node), _offsets(n_edge)
        v = int(node_offsets[-1])
        if obs:
            nodes = np.concatenate([o.nodes for o in obs])
            bits = _as_bits(np.concatenate(bit_parts))
            links = np.concatenate([o.edge_links for o in obs]).astype(np.int64, copy=False)
        else:
            nodes = np.zeros((0, width), np.float32)
            bits, links = np.zeros(0, np.uint16), np.zeros((0, 2), np.int64)
        # a one-hot row: its largest entry is 1 and it is the row's only non-zero entry
        onehot = nodes[:, :num_classes]
        node_class = onehot.argmax(axis=1).astype(np.int8) if v else np.zeros(0, np.int8)
        row_max_one = onehot.max(axis=1, initial=0) == 1
        if np.count_nonzero(onehot) != v or np.count_nonzero(row_max_one) != v:
            k = int(np.flatnonzero((np.count_nonzero(onehot, axis=1) != 1) | ~row_max_one)[0])
            g = int(np.searchsorted(node_offsets, k, side="right") - 1)
            raise ValueError(f"observation {g}, node {k - node_offsets[g]}: not a {num_classes}-class one-hot")
        shift = np.repeat(node_offsets[:-1], n_edge)
        senders, receivers = links[:, 0] + shift, links[:, 1] + shift
        if features != "all":
            senders, receivers, bits, n_edge = filter_edges(senders, receivers, bits, n_edge, features)
            edge_offsets = _offsets(n_edge)
        if isinstance(mirrored, bool | np.bool_):
            mirrored = np.full(len(obs), mirrored, dtype=bool)
        else:
            mirrored = np.asarray(mirrored, dtype=bool)
            if mirrored.shape != (len(obs),):
                raise ValueError(f"mirrored: one flag, or one per observation ({len(obs)}); got shape {mirrored.shape}")

        node_box = None
        centroid = np.full((v, 3), np.nan, dtype=np.float32)
        if include_boxes:
            box = nodes[:, num_classes:]
            valid = box[:, 6] > 0
            node_box = np.full((v, 6), np.nan)
            node_box[valid] = box[valid, :6].astype(np.float64) * 1000.0
            centroid = ((node_box[:, 0::2] + node_box[:, 1::2]) / 2).astype(np.float32)
        unknown = np.full(v, -1, dtype=np.int64)
        return cls(
            node_class=node_class,
            node_centroid=centroid,
            node_instance=unknown,
            node_age=unknown.astype(np.int16),
            node_source=unknown.copy(),
            edge_bits=bits,
            senders=senders,
            receivers=receivers,
            node_offsets=node_offsets,
            edge_offsets=edge_offsets,
            mirrored=mirrored,
            feature_mode=features,
            num_classes=num_classes,
            node_box=node_box,
        )


class GraphInstances(Sequence):
    """Every graph of a :class:`GraphBatch` as an observation (:meth:`GraphBatch.instance`), encoded once.

    The environment's per-step path: node features are dense float32 from the start; edge features are kept as 0/1
    bytes (a quarter of the memory traffic) and widened to float32 per item, which also gives the item its own array.
    Every item is fresh arrays (users keep observations, so they must not share memory).
    """

    def __init__(self, batch: GraphBatch, *, include_boxes: bool = False) -> None:
        self.batch = batch
        self.nodes = _instance_nodes(batch.node_class, batch.node_box, batch.num_classes, include_boxes)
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


class SceneGraphs:
    """Per-frame scene-graph tables of one or more recordings, from which batches of windowed graphs are cut.

    Frames are addressed by a *global frame index* over the concatenated recordings:
    ``frame_index(r, t) = recording_starts[r] + t``.

    ``context`` names context nodes to add to every frame (see the module docstring); ``context_boxes`` then gives
    each recording's boxes (only called when ``context`` is not empty, so boxes are computed lazily).
    """

    def __init__(
        self,
        recordings: Sequence[Recording],
        *,
        context: Sequence[str] = (),
        context_boxes: ContextBoxes | None = None,
    ) -> None:
        recordings = list(recordings)
        if not recordings:
            raise ValueError("SceneGraphs needs at least one recording")
        self.context: tuple[str, ...] = check_context(context)
        self.num_classes: int = class_count(self.context)
        if self.context:
            if context_boxes is None:
                raise ValueError(f"context nodes {list(self.context)} need context_boxes (recording -> boxes by name)")
            recordings = [add_context_nodes(r, context_boxes(r), self.context) for r in recordings]
        self.keys: tuple[str, ...] = tuple(r.key for r in recordings)
        frames_per_rec = np.array([r.num_frames for r in recordings], dtype=np.int64)
        self.recording_starts = _offsets(frames_per_rec)
        num_frames = int(self.recording_starts[-1])
        self.frame_recording = np.repeat(np.arange(len(recordings)), frames_per_rec)
        self.frame_first = self.recording_starts[self.frame_recording]

        counts = np.concatenate([r.counts for r in recordings])
        self.node_offsets = _offsets(counts)
        self.class_ids = np.concatenate([r.class_ids for r in recordings]).astype(np.int8)
        inst_base = _offsets(np.array([len(r.instance_names) for r in recordings]))
        self.instance_ids = np.concatenate(
            [r.instance_ids.astype(np.int64) + inst_base[i] for i, r in enumerate(recordings)]
        )
        boxes = np.concatenate([r.boxes for r in recordings])
        self.boxes = boxes
        self.centroids = ((boxes[:, 0::2] + boxes[:, 1::2]) / 2).astype(np.float32)
        self.labels = np.concatenate(
            [r.labels if r.labels is not None else np.full((2, r.num_frames), -1, dtype=np.int16) for r in recordings],
            axis=1,
        ).astype(np.int16)

        # Spatial edge table: the non-empty ordered pairs of every frame, subject-major within a frame.
        pair_counts = counts**2
        pair_offsets = _offsets(pair_counts)
        relations = np.concatenate([r.relations for r in recordings])
        pairs = np.flatnonzero(relations)
        pair_frame = np.repeat(np.arange(num_frames), pair_counts)[pairs]
        local = pairs - pair_offsets[pair_frame]
        n = counts[pair_frame]
        sp_send, sp_recv = local // n, local % n
        sp_bits = relations[pairs].astype(np.uint16)
        sp_counts = np.bincount(pair_frame, minlength=num_frames)

        # Temporal edge table: node m of frame f -> the node of the same instance in frame f - 1.
        node_frame = np.repeat(np.arange(num_frames), counts)
        key_size = int(self.instance_ids.max(initial=0)) + 1
        cur_key = node_frame * key_size + self.instance_ids
        prev_key = (node_frame + 1) * key_size + self.instance_ids  # a node seen as the past of frame f + 1
        order = np.argsort(prev_key, kind="stable")
        sorted_prev = prev_key[order]
        lo = np.searchsorted(sorted_prev, cur_key, side="left")
        hi = np.searchsorted(sorted_prev, cur_key, side="right")
        matches = hi - lo
        tp_cur = np.repeat(np.arange(len(cur_key)), matches)
        tp_past = order[_concat_ranges(lo, matches)]
        tp_frame = node_frame[tp_cur]
        tp_send = tp_cur - self.node_offsets[tp_frame]
        tp_recv = tp_past - self.node_offsets[tp_frame - 1]
        tp_counts = np.bincount(tp_frame, minlength=num_frames)

        # One edge table: all spatial edges, then all temporal edges, each grouped by frame.
        self.edge_senders = np.concatenate([sp_send, tp_send]).astype(np.int64)
        self.edge_receivers = np.concatenate([sp_recv, tp_recv]).astype(np.int64)
        self.edge_bits = np.concatenate([sp_bits, np.full(len(tp_send), TEMPORAL_BIT, dtype=np.uint16)])
        self.spatial_starts = _offsets(sp_counts)[:-1]
        self.spatial_counts = sp_counts
        self.temporal_starts = _offsets(tp_counts)[:-1] + len(sp_send)
        self.temporal_counts = tp_counts

    @property
    def num_frames(self) -> int:
        return int(self.recording_starts[-1])

    def frame_index(self, recording: int, frame: int | np.ndarray) -> np.ndarray:
        """Global frame index of ``frame`` (scalar or array) of recording number ``recording``."""
        frames = np.asarray(frame, dtype=np.int64)
        length = self.recording_starts[recording + 1] - self.recording_starts[recording]
        if np.any((frames < 0) | (frames >= length)):
            raise IndexError(f"{self.keys[recording]}: frame out of range 0..{length - 1}")
        return self.recording_starts[recording] + frames

    def batch(
        self,
        frames: Sequence[int] | np.ndarray,
        *,
        window: int = 10,
        mirror: bool | Sequence[bool] | np.ndarray = False,
        features: str = "all",
        boxes: bool = False,
        mirroring: str = MIRRORING,
    ) -> GraphBatch:
        """The windowed scene graphs of the given global frames, as one :class:`GraphBatch`.

        ``mirror`` (one flag, or one per frame) gives the left hand's view of that sample, by the rule
        ``mirroring`` (:data:`MIRRORINGS`: the mirror image by default, ``"lateral-bits"`` for v1's graphs): its
        classes and bits, and under ``"mirror-image"`` its ``node_box`` and ``node_centroid`` too. ``boxes`` sets the
        nodes' boxes (``node_box``) in every feature mode (the box modes always have them), e.g. for observations
        with boxes (:meth:`GraphBatch.instance`).
        """
        check_mirroring(mirroring)
        if features not in FEATURE_MODES:
            raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
        if window < 1:
            raise ValueError(f"window must be at least 1 frame, got {window}")
        frames = np.asarray(frames, dtype=np.int64).reshape(-1)
        if np.any((frames < 0) | (frames >= self.num_frames)):
            raise IndexError(f"global frame index out of range 0..{self.num_frames - 1}")
        mirrored = np.broadcast_to(np.asarray(mirror, dtype=bool), frames.shape).copy()
        b = len(frames)

        # Window slots, oldest frame first; slots before the recording's first frame are dropped.
        lag = np.arange(window - 1, -1, -1, dtype=np.int64)
        slot_frames = frames[:, None] - lag[None, :]
        valid = slot_frames >= self.frame_first[frames][:, None]
        slot_frame = slot_frames[valid]
        slot_graph = np.repeat(np.arange(b), valid.sum(axis=1))
        slot_age = np.broadcast_to(lag, valid.shape)[valid]
        first_slot = np.zeros(len(slot_frame), dtype=bool)
        first_slot[_offsets(valid.sum(axis=1))[:-1]] = True

        # Nodes.
        slot_nodes = self.node_offsets[slot_frame + 1] - self.node_offsets[slot_frame]
        slot_node_start = _offsets(slot_nodes)
        node_src = _concat_ranges(self.node_offsets[slot_frame], slot_nodes)
        node_offsets = slot_node_start[np.r_[_offsets(valid.sum(axis=1))]]

        # Edges: per slot its spatial edges, then its temporal edges to the previous slot (none for the oldest).
        sp_len = self.spatial_counts[slot_frame]
        tp_len = np.where(first_slot, 0, self.temporal_counts[slot_frame])
        starts = np.stack([self.spatial_starts[slot_frame], self.temporal_starts[slot_frame]], axis=1).ravel()
        lengths = np.stack([sp_len, tp_len], axis=1).ravel()
        send_base = np.repeat(slot_node_start[:-1], 2)
        prev_start = np.r_[0, slot_node_start[:-2]]
        recv_base = np.stack([slot_node_start[:-1], prev_start], axis=1).ravel()
        edge_src = _concat_ranges(starts, lengths)
        senders = self.edge_senders[edge_src] + np.repeat(send_base, lengths)
        receivers = self.edge_receivers[edge_src] + np.repeat(recv_base, lengths)
        bits = self.edge_bits[edge_src]
        per_graph = np.bincount(np.repeat(slot_graph, 2), weights=lengths, minlength=b).astype(np.int64)

        if features != "all":
            senders, receivers, bits, per_graph = filter_edges(senders, receivers, bits, per_graph, features)

        node_class = self.class_ids[node_src]
        node_centroid = self.centroids[node_src]
        node_box = self.boxes[node_src] if boxes or features in BOX_FEATURE_MODES else None
        if mirrored.any():
            node_mirror = np.repeat(mirrored, np.diff(node_offsets))
            node_class = np.where(node_mirror, mirror_classes(node_class), node_class)
            edge_mirror = np.repeat(mirrored, per_graph)
            bits = np.where(edge_mirror, mirror_bits(bits), bits)
            if mirroring == "mirror-image":  # negating x commutes with the centroid and the mm -> m scaling
                node_centroid = np.where(node_mirror[:, None], node_centroid * _LATERAL_FLIP, node_centroid)
                if node_box is not None:
                    node_box = np.where(node_mirror[:, None], mirror_boxes(node_box), node_box)

        return GraphBatch(
            node_class=node_class.astype(np.int8, copy=False),
            node_centroid=node_centroid,
            node_instance=self.instance_ids[node_src],
            node_age=np.repeat(slot_age, slot_nodes).astype(np.int16),
            node_source=node_src,
            edge_bits=bits.astype(np.uint16, copy=False),
            senders=senders,
            receivers=receivers,
            node_offsets=node_offsets,
            edge_offsets=_offsets(per_graph),
            mirrored=mirrored,
            feature_mode=features,
            num_classes=self.num_classes,
            node_box=node_box,
        )


def scene_graph(
    recording: Recording,
    frame: int,
    *,
    window: int = 10,
    mirror: bool = False,
    features: str = "all",
    context: Sequence[str] = (),
    context_boxes: ContextBoxes | None = None,
    mirroring: str = MIRRORING,
) -> GraphBatch:
    """The windowed scene graph of one frame of one recording (a batch of one graph; ``mirror`` by ``mirroring``)."""
    graphs = SceneGraphs([recording], context=context, context_boxes=context_boxes)
    return graphs.batch(
        graphs.frame_index(0, frame), window=window, mirror=mirror, features=features, mirroring=mirroring
    )
