"""Per-frame scene-graph tables of whole recordings (:class:`SceneGraphs`), from which windowed batches are cut."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..recording import Recording
from .batch import GraphBatch
from .context import ContextBoxes, check_context, class_count, with_context_objects
from .edges import (
    _LATERAL_FLIP,
    BOX_FEATURE_MODES,
    FEATURE_MODES,
    MIRRORING,
    TEMPORAL_BIT,
    check_mirroring,
    filter_edges,
    mirror_bits,
    mirror_boxes,
    mirror_classes,
)
from .ranges import concat_ranges, offsets

WINDOW: int = 1
"""The one default window, in frames, of every API that takes one (:meth:`SceneGraphs.batch`, :func:`scene_graph`,
the environment, an agent without a ``window``, ``HandSamples``, ``TorchAgent``): the current frame only, what a
Gymnasium observation of a frame is; the paper's temporal window, 10, is asked for by name (``window=10``)."""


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
            recordings = [with_context_objects(r, context_boxes(r), self.context) for r in recordings]
        self.keys: tuple[str, ...] = tuple(r.key for r in recordings)
        frames_per_rec = np.array([r.num_frames for r in recordings], dtype=np.int64)
        self.recording_starts = offsets(frames_per_rec)
        num_frames = int(self.recording_starts[-1])
        self.frame_recording = np.repeat(np.arange(len(recordings)), frames_per_rec)
        self.frame_first = self.recording_starts[self.frame_recording]

        counts = np.concatenate([r.counts for r in recordings])
        self.node_offsets = offsets(counts)
        self.class_ids = np.concatenate([r.class_ids for r in recordings]).astype(np.int8)
        inst_base = offsets(np.array([len(r.instance_names) for r in recordings]))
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
        pair_offsets = offsets(pair_counts)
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
        tp_past = order[concat_ranges(lo, matches)]
        tp_frame = node_frame[tp_cur]
        tp_send = tp_cur - self.node_offsets[tp_frame]
        tp_recv = tp_past - self.node_offsets[tp_frame - 1]
        tp_counts = np.bincount(tp_frame, minlength=num_frames)

        # One edge table: all spatial edges, then all temporal edges, each grouped by frame.
        self.edge_senders = np.concatenate([sp_send, tp_send]).astype(np.int64)
        self.edge_receivers = np.concatenate([sp_recv, tp_recv]).astype(np.int64)
        self.edge_bits = np.concatenate([sp_bits, np.full(len(tp_send), TEMPORAL_BIT, dtype=np.uint16)])
        self.spatial_starts = offsets(sp_counts)[:-1]
        self.spatial_counts = sp_counts
        self.temporal_starts = offsets(tp_counts)[:-1] + len(sp_send)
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
        window: int = WINDOW,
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
        first_slot[offsets(valid.sum(axis=1))[:-1]] = True

        # Nodes.
        slot_nodes = self.node_offsets[slot_frame + 1] - self.node_offsets[slot_frame]
        slot_node_start = offsets(slot_nodes)
        node_src = concat_ranges(self.node_offsets[slot_frame], slot_nodes)
        node_offsets = slot_node_start[np.r_[offsets(valid.sum(axis=1))]]

        # Edges: per slot its spatial edges, then its temporal edges to the previous slot (none for the oldest).
        sp_len = self.spatial_counts[slot_frame]
        tp_len = np.where(first_slot, 0, self.temporal_counts[slot_frame])
        starts = np.stack([self.spatial_starts[slot_frame], self.temporal_starts[slot_frame]], axis=1).ravel()
        lengths = np.stack([sp_len, tp_len], axis=1).ravel()
        send_base = np.repeat(slot_node_start[:-1], 2)
        prev_start = np.r_[0, slot_node_start[:-2]]
        recv_base = np.stack([slot_node_start[:-1], prev_start], axis=1).ravel()
        edge_src = concat_ranges(starts, lengths)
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
            edge_offsets=offsets(per_graph),
            mirrored=mirrored,
            feature_mode=features,
            num_classes=self.num_classes,
            node_box=node_box,
        )


def scene_graph(
    recording: Recording,
    frame: int,
    *,
    window: int = WINDOW,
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
