"""Context nodes: the static table and head objects a graph may carry after a frame's tracked instances.

The extended class vocabulary (:data:`NODE_CLASSES`: the 16 dataset classes, then table 16, head 17), the canonical
order and check of a ``context`` option, and :func:`with_context_objects`, which appends the objects to a recording
as extra instances (what :class:`~bimanual_bench.graphs.SceneGraphs` then turns into nodes and edges).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from .. import vocab
from ..recording import Recording

NUM_NODE_CLASSES: int = len(vocab.OBJECTS)
"""16: the dataset's classes, the width of the paper's node one-hot."""

CONTEXT_NODES: tuple[str, ...] = ("table", "head")
"""The optional context nodes, in the order they follow a frame's instances."""
NODE_CLASSES: tuple[str, ...] = (*vocab.OBJECTS, *CONTEXT_NODES)
"""The extended class vocabulary of graphs with context nodes: the 16 dataset classes, then table (16), head (17)."""
CONTEXT_CLASS: dict[str, int] = {name: NUM_NODE_CLASSES + i for i, name in enumerate(CONTEXT_NODES)}
ContextBoxes = Callable[[Recording], Mapping[str, np.ndarray]]
"""Gives a recording's static context boxes by name (``(x0, x1, y0, y1, z0, z1)`` mm; NaN = unknown)."""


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


def with_context_objects(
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
    from ..perception.relations import compute_relation_bits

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
