"""Shared test helpers: small recordings built by hand."""

from __future__ import annotations

import numpy as np

from bimanual_bench import vocab
from bimanual_bench.recording import Recording


def make_recording(
    frames: list[list[str]],
    relations: list[dict[tuple[int, int], list[str]]],
    *,
    key: str = "subject_1/task_1_k_cooking/take_0",
    fps: float = 30.0,
    labels: np.ndarray | None = None,
    boxes: np.ndarray | None = None,
) -> Recording:
    """A recording from per-frame instance names (``<class>_<n>``) and per-frame relations by name."""
    names: list[str] = []
    class_ids, instance_ids, rel_bits = [], [], []
    for objects, frame_rel in zip(frames, relations):
        for inst in objects:
            if inst not in names:
                names.append(inst)
            instance_ids.append(names.index(inst))
            class_ids.append(vocab.OBJECT_ID[inst.rsplit("_", 1)[0]])
        n = len(objects)
        bits = np.zeros((n, n), dtype=np.uint16)
        for (i, j), rels in frame_rel.items():
            for r in rels:
                bits[i, j] |= np.uint16(1 << vocab.RELATION_ID[r])
        rel_bits.append(bits.ravel())
    counts = [len(f) for f in frames]
    m = sum(counts)
    offsets = np.zeros(len(frames) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    if boxes is None:
        boxes = np.tile(np.array([0.0, 10.0, 0.0, 10.0, -1010.0, -1000.0]), (m, 1))
    return Recording(
        key=key,
        fps=fps,
        frame_offsets=offsets,
        class_ids=np.array(class_ids, dtype=np.int8),
        instance_ids=np.array(instance_ids, dtype=np.int32),
        instance_names=tuple(names),
        boxes=boxes,
        past_boxes=boxes.copy(),
        certainties=np.ones(m),
        detector_class=np.array([vocab.DETECTOR_CLASS_INDEX[c] for c in class_ids], dtype=np.int16),
        colours=np.zeros((m, 3), dtype=np.uint8),
        relations=np.concatenate(rel_bits) if rel_bits else np.zeros(0, dtype=np.uint16),
        labels=labels,
    )
