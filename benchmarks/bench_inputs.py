"""Benchmark inputs: realistic-size synthetic recordings built directly as arrays."""

from __future__ import annotations

import numpy as np

from bimanual_bench.recording import Recording


def synthetic_recording(num_frames: int = 2000, objects: int = 7, *, seed: int = 0) -> Recording:
    """A recording of ``objects`` persistent instances per frame; ~90 % of ordered pairs hold some relation."""
    rng = np.random.default_rng(seed)
    m = num_frames * objects
    rel = rng.integers(1, 1 << 15, size=(num_frames, objects, objects)).astype(np.uint16)
    rel[rng.random(rel.shape) < 0.1] = 0
    rel[:, np.arange(objects), np.arange(objects)] = 0
    boxes = np.sort(rng.normal(0, 300, size=(m, 3, 2)), axis=2).reshape(m, 6)
    return Recording(
        key="subject_1/task_1_k_cooking/take_0",
        fps=30.0,
        frame_offsets=np.arange(num_frames + 1, dtype=np.int64) * objects,
        class_ids=np.tile(
            np.array([15, 14, 0, 4, 6, 7, 9][:objects] + [1] * max(0, objects - 7), dtype=np.int8), num_frames
        ),
        instance_ids=np.tile(np.arange(objects, dtype=np.int32), num_frames),
        instance_names=tuple(f"obj_{i}" for i in range(objects)),
        boxes=boxes,
        past_boxes=boxes.copy(),
        certainties=np.ones(m),
        detector_class=np.zeros(m, dtype=np.int16),
        colours=np.zeros((m, 3), dtype=np.uint8),
        relations=rel.ravel(),
        labels=rng.integers(0, 14, size=(2, num_frames)).astype(np.int16),
    )
