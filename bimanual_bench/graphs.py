"""Scene graphs: the classifier's input, built as one flat batch of many graphs.

The paper's scene graph of a frame has one node per tracked instance (in the frame's list order, feature one-hot over
the 16 classes) and one directed edge *subject → object* per ordered pair with at least one relation (feature
multi-hot over 16: the 15 relations and the temporal bit). For a hand's sample at frame ``t`` the graphs of frames
``t - window + 1 .. t`` (fewer at a recording's start) form one disjoint-union graph, oldest frame first; *temporal
edges* link each node of frame ``k`` to the node of the same instance in frame ``k - 1`` (directed current → past,
feature: the temporal bit only). Spatial and temporal edges are mutually exclusive.

Mirroring gives the left hand's view: the LeftHand/RightHand one-hots and the *left of*/*right of* bits swap;
nothing else changes.

Feature modes (the paper's ablations), one rule for all of them: a mode keeps a subset of the 16 edge bits, and an
edge exists iff it keeps at least one bit (as in the full graph, where an edge exists iff a relation holds).

- ``"all"``: every relation (the reference model).
- ``"contact"``: only the *contact* bit of spatial edges; temporal edges stay.
- ``"centroids"``: no spatial relations at all (only temporal edges); nodes carry the instance's 3D box centroid
  (in metres, after the 16 class one-hots; an instance whose box is NaN gets a zero centroid, and
  :attr:`GraphBatch.node_box_valid` says which).
- single frame (the *no temporal* ablation) is ``window=1`` with any mode.

A batch is one flat structure like Graph Nets' ``GraphsTuple`` or PyG's ``Batch``: concatenated nodes and edges,
``senders``/``receivers`` indexing the batch's nodes, and per-graph offsets. :class:`SceneGraphs` precomputes the
per-frame edge tables of whole recordings once, so cutting a batch of windows is a few vectorised gathers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import vocab
from .recording import Recording

FEATURE_MODES: tuple[str, ...] = ("all", "contact", "centroids")

TEMPORAL_BIT = np.uint16(1 << vocab.TEMPORAL)
_CONTACT_BIT = np.uint16(1 << vocab.RELATION_ID["contact"])
_LEFT_OF = vocab.RELATION_ID["left of"]
_RIGHT_OF = vocab.RELATION_ID["right of"]
_KEEP_BITS = {
    "all": np.uint16(0xFFFF),
    "contact": np.uint16(_CONTACT_BIT | TEMPORAL_BIT),
    "centroids": TEMPORAL_BIT,
}
_EDGE_BIT = (np.uint16(1) << np.arange(vocab.NUM_EDGE_FEATURES, dtype=np.uint16)).astype(np.uint16)
NUM_NODE_CLASSES: int = len(vocab.OBJECTS)


def mirror_classes(class_ids: np.ndarray) -> np.ndarray:
    """Swap the LeftHand and RightHand class ids; every other class is unchanged."""
    class_ids = np.asarray(class_ids)
    hand = class_ids >= min(vocab.LEFT_HAND, vocab.RIGHT_HAND)
    return np.where(hand, vocab.LEFT_HAND + vocab.RIGHT_HAND - class_ids, class_ids).astype(class_ids.dtype)


def mirror_bits(bits: np.ndarray) -> np.ndarray:
    """Swap the *left of* and *right of* bits of uint16 edge bit masks; every other bit is unchanged."""
    bits = np.asarray(bits, dtype=np.uint16)
    left = (bits >> _LEFT_OF) & 1
    right = (bits >> _RIGHT_OF) & 1
    cleared = bits & np.uint16(~((1 << _LEFT_OF) | (1 << _RIGHT_OF)) & 0xFFFF)
    return (cleared | (left << _RIGHT_OF) | (right << _LEFT_OF)).astype(np.uint16)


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
    """

    node_class: np.ndarray  # int8 [V], dataset object ids (after mirroring)
    node_centroid: np.ndarray  # float32 [V, 3], box centroid in mm (NaN where the box is NaN)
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

    @property
    def num_graphs(self) -> int:
        return len(self.node_offsets) - 1

    @property
    def n_node(self) -> np.ndarray:
        """Nodes per graph, int64 ``[B]``."""
        return np.diff(self.node_offsets)

    @property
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
        return NUM_NODE_CLASSES + (3 if self.feature_mode == "centroids" else 0)

    def node_features(self, dtype: np.dtype = np.float32) -> np.ndarray:
        """Dense node features: class one-hot ``[V, 16]``, plus the centroid in metres in ``"centroids"`` mode."""
        v = len(self.node_class)
        out = np.zeros((v, self.node_feature_size), dtype=dtype)
        out[np.arange(v), self.node_class] = 1
        if self.feature_mode == "centroids":
            centroid = np.where(self.node_box_valid[:, None], self.node_centroid, 0.0)
            out[:, NUM_NODE_CLASSES:] = centroid / 1000.0
        return out

    def edge_features(self, dtype: np.dtype = np.float32) -> np.ndarray:
        """Dense edge features: multi-hot ``[E, 16]`` over the 15 relations and the temporal bit."""
        return ((self.edge_bits[:, None] & _EDGE_BIT) != 0).astype(dtype)


class SceneGraphs:
    """Per-frame scene-graph tables of one or more recordings, from which batches of windowed graphs are cut.

    Frames are addressed by a *global frame index* over the concatenated recordings:
    ``frame_index(r, t) = recording_starts[r] + t``.
    """

    def __init__(self, recordings: Sequence[Recording]) -> None:
        recordings = list(recordings)
        if not recordings:
            raise ValueError("SceneGraphs needs at least one recording")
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
    ) -> GraphBatch:
        """The windowed scene graphs of the given global frames, as one :class:`GraphBatch`.

        ``mirror`` (one flag, or one per frame) gives the left hand's view of that sample.
        """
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
            bits = bits & _KEEP_BITS[features]
            keep = bits != 0
            edge_graph = np.repeat(np.arange(b), per_graph)
            senders, receivers, bits = senders[keep], receivers[keep], bits[keep]
            per_graph = np.bincount(edge_graph[keep], minlength=b).astype(np.int64)

        node_class = self.class_ids[node_src]
        if mirrored.any():
            node_mirror = np.repeat(mirrored, np.diff(node_offsets))
            node_class = np.where(node_mirror, mirror_classes(node_class), node_class)
            edge_mirror = np.repeat(mirrored, per_graph)
            bits = np.where(edge_mirror, mirror_bits(bits), bits)

        return GraphBatch(
            node_class=node_class.astype(np.int8, copy=False),
            node_centroid=self.centroids[node_src],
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
        )


def scene_graph(
    recording: Recording, frame: int, *, window: int = 10, mirror: bool = False, features: str = "all"
) -> GraphBatch:
    """The windowed scene graph of one frame of one recording (a batch of one graph)."""
    graphs = SceneGraphs([recording])
    return graphs.batch(graphs.frame_index(0, frame), window=window, mirror=mirror, features=features)
