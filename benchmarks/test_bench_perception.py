"""Stages 2–3 throughput on 640×480 frames with 8 object detections and 2 hands (target: ≥ 30 frames/s on 2 cores).

The scene (:func:`bimanual_bench.perception.synthetic.table_scene`): a table ~1.2 m from the camera with 8 objects of
the dataset's sizes, the subject's torso, head and arms behind it, two hands moving above it and a wall at 3.5 m;
depth noise grows with distance² (1.5 mm at 1 m) and 3 % of the pixels have no depth.

- ``test_bench_stages_2_3[workers]``: :meth:`FrameExtractor.process` on decoded depth frames and parsed stage-1
  frames (stage 2: 3D boxes, tracking, smoothing; stage 3: relations), the patches of a frame on 1 or 2 threads.
  ``extra_info``: ``frames_per_s`` (best round), ``frames_per_s_mean``, ``cpu_ms_per_frame`` (process CPU time, all
  threads) and ``frames_per_cpu_s`` (its inverse: with 1 worker the rate of one core of its own, the figure that
  does not depend on what else runs), the object points per frame before and after the voxel grid, and the
  machine's load average (the benchmark shares its 2 cores with whatever else runs).
- ``test_bench_extract_recording[workers]``: the same from files (PNG decoding and JSON parsing included).
- ``test_bench_without_voxel_grid`` / ``test_bench_plain_kdtree_clustering`` / ``test_bench_bfs_clustering``: the
  straightforward ways on a subset of the frames, with ``speedup`` = their time / the optimised time on the same
  subset in ``extra_info``.

Measure with ``python -m pytest benchmarks/test_bench_perception.py --benchmark-enable -s``; with the default
``--benchmark-disable`` each runs once as a plain test.
"""

from __future__ import annotations

import os
import time
from collections import deque

import numpy as np
import pytest
from scipy.spatial import cKDTree

from bimanual_bench.perception.boxes import patch_bounds
from bimanual_bench.perception.cloud import TableCrop, voxel_downsample
from bimanual_bench.perception.clustering import _first_order_labels, kdtree_labels
from bimanual_bench.perception.pipeline import FrameExtractor, extract_recording
from bimanual_bench.perception.synthetic import scene_frames, table_scene, write_inputs

FRAMES = 12
SUBSET = 2  # frames for the slow comparisons
OBJECTS = 8
TARGET_FPS = 30.0
KEY = "subject_1/task_1_k_cooking/take_0"


@pytest.fixture(scope="module")
def scene():
    sc = table_scene(OBJECTS, seed=0)
    depths, dets, poses, _ = scene_frames(sc, FRAMES, seed=0)
    return sc, TableCrop.from_cam_norm(sc.cam_norm), depths, dets, poses


def run_frames(scene, frames: int = FRAMES, **options) -> list:
    sc, table, depths, dets, poses = scene
    with FrameExtractor(sc.camera, table, **options) as ex:
        return [ex.process(depths[t], dets[t], poses[t], t * 1000 / 30) for t in range(frames)]


def best_time(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _record(benchmark, frames: int, **extra) -> None:
    benchmark.extra_info.update(extra)
    if benchmark.disabled or benchmark.stats is None:
        return
    best, mean = benchmark.stats.stats.min, benchmark.stats.stats.mean
    benchmark.extra_info["frames"] = frames
    benchmark.extra_info["frames_per_s"] = round(frames / best, 1)
    benchmark.extra_info["frames_per_s_mean"] = round(frames / mean, 1)
    more = "".join(f", {k} {v}" for k, v in extra.items())
    print(f"\n{benchmark.name}: {frames / best:.1f} frames/s best, {frames / mean:.1f} mean ({frames} frames{more})")


@pytest.mark.parametrize("workers", [1, 2])
def test_bench_stages_2_3(benchmark, scene, workers):
    results = benchmark(run_frames, scene, workers=workers)
    assert [len(r.tracked) for r in results] == [OBJECTS + 2] * FRAMES
    assert all(r.relations.any() for r in results)
    start = time.process_time()
    run_frames(scene, workers=workers)
    cpu_ms = (time.process_time() - start) / FRAMES * 1e3
    sc, table, depths, dets, _ = scene
    raw = down = 0
    for b in dets[0].boxes:
        r0, r1, c0, c1 = patch_bounds(b, 640, 480)
        dp = depths[0][r0:r1, c0:c1]
        pts = sc.camera.rays[r0:r1, c0:c1][dp > 0] * dp[dp > 0][:, None]
        pts = pts[~table.inside(pts)]
        raw += len(pts)
        down += len(voxel_downsample(pts))
    _record(
        benchmark,
        FRAMES,
        workers=workers,
        cpu_ms_per_frame=round(cpu_ms, 1),
        frames_per_cpu_s=round(1000 / cpu_ms, 1),
        object_points_per_frame=raw,
        after_voxel_grid=down,
        target_frames_per_s=TARGET_FPS,
        load_average=round(os.getloadavg()[0], 2),
    )


@pytest.mark.parametrize("workers", [1, 2])
def test_bench_extract_recording(benchmark, scene, tmp_path_factory, workers):
    sc, _, depths, dets, poses = scene
    root = tmp_path_factory.mktemp("kit")
    write_inputs(root, KEY, depths, dets, poses, cam_norm=sc.cam_norm, rgb=False)
    rec = benchmark(extract_recording, root, KEY, progress=False, workers=workers)
    assert rec.num_frames == FRAMES and rec.counts.tolist() == [OBJECTS + 2] * FRAMES
    _record(benchmark, FRAMES, workers=workers, includes="PNG decoding, JSON parsing")


def _compare(benchmark, scene, label: str, rounds: int, frames: int = SUBSET, **options) -> tuple[list, list]:
    """Benchmark a straightforward variant on a few frames; ``speedup`` = its best time / the optimised best time
    (both single-threaded)."""
    fast = run_frames(scene, frames)
    start = time.perf_counter()
    slow = benchmark.pedantic(run_frames, args=(scene, frames), kwargs=options, rounds=rounds, iterations=1)
    taken = time.perf_counter() - start
    if not benchmark.disabled and benchmark.stats is not None:
        taken = benchmark.stats.stats.min
    optimised = best_time(lambda: run_frames(scene, frames))
    _record(benchmark, frames, what=label, speedup=round(taken / optimised, 1))
    return fast, slow


def test_bench_without_voxel_grid(benchmark, scene):
    fast, slow = _compare(benchmark, scene, "clustering the raw patch points", 3, downsample=False)
    # Same objects, boxes a few mm apart (centroids vs raw points).
    for f, s in zip(fast, slow):
        assert f.tracked.names == s.tracked.names
        assert np.abs(f.tracked.boxes - s.tracked.boxes).max() < 30


def test_bench_plain_kdtree_clustering(benchmark, scene):
    fast, slow = _compare(
        benchmark, scene, "every pair within 25 mm (k-d tree) + union-find", 3, labeller=kdtree_labels
    )
    for f, s in zip(fast, slow):  # exactly the same clusters
        assert np.array_equal(f.tracked.boxes, s.tracked.boxes)


def bfs_labels(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, int]:
    """PCL's EuclideanClusterExtraction as written: a breadth-first search with one radius query per point."""
    tree = cKDTree(points)
    labels = np.full(len(points), -1, dtype=np.int64)
    count = 0
    for seed in range(len(points)):
        if labels[seed] >= 0:
            continue
        labels[seed] = count
        queue = deque([seed])
        while queue:
            p = queue.popleft()
            for q in tree.query_ball_point(points[p], tolerance):
                if labels[q] < 0:
                    labels[q] = count
                    queue.append(q)
        count += 1
    return _first_order_labels(labels)


def test_bench_bfs_clustering(benchmark, scene):
    fast, slow = _compare(
        benchmark, scene, "breadth-first search, one radius query per point", 1, frames=1, labeller=bfs_labels
    )
    for f, s in zip(fast, slow):
        assert np.array_equal(f.tracked.boxes, s.tracked.boxes)
