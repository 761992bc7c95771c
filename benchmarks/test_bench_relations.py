"""Stage 3 throughput: the vectorised relation engine against a straightforward per-pair Python loop.

Measure with ``python -m pytest benchmarks/test_bench_relations.py --benchmark-enable -s``; each benchmark records
``frames_per_s`` (fastest round) and ``frames_per_s_mean`` in ``extra_info`` and prints them. With the default
``--benchmark-disable`` each runs once as a plain test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.perception.relations import MODES, compute_relations

FRAMES = 10_000
LOOP_FRAMES = 100
OBJECTS = 8
ZETA = 30.0


def table_scene(frames: int, n: int = OBJECTS, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seeded boxes of a table scene in the camera frame (mm): two hands and objects on a table ~1.1 m away.

    Objects 0..n-3 rest on the table (y ≈ −800), the last two are hands above it; some are stacked or held so
    contacts occur; each object is displaced 0..40 mm since its past box; ~1% of boxes are missing (NaN).
    """
    rng = np.random.default_rng(seed)
    size = rng.uniform(40, 250, (frames, n, 3))
    size[:, -2:] = rng.uniform(80, 160, (frames, 2, 3))  # hands
    x0 = rng.uniform(-400, 400, (frames, n))
    z0 = rng.uniform(-1300, -900, (frames, n))
    y0 = np.full((frames, n), -800.0) + rng.uniform(0, 5, (frames, n))
    y0[:, -2:] = rng.uniform(-800, -500, (frames, 2))
    # pull about a third of the objects next to another one, so pairs touch or overlap
    near = rng.random((frames, n)) < 0.35
    other = rng.integers(0, n, (frames, n))
    rows = np.arange(frames)[:, None]
    x0 = np.where(near, x0[rows, other] + rng.uniform(-60, 60, (frames, n)), x0)
    z0 = np.where(near, z0[rows, other] + rng.uniform(-60, 60, (frames, n)), z0)
    lo = np.stack([x0, y0, z0], axis=-1)
    boxes = np.stack([lo, lo + size], axis=-1).reshape(frames, n, 6)
    move = rng.normal(0, 1, (frames, n, 3))
    move *= rng.choice([0.0, 5.0, 12.0, 25.0, 40.0], (frames, n, 1)) / np.linalg.norm(move, axis=-1, keepdims=True)
    past = boxes + np.repeat(move, 2, axis=-1)
    boxes[rng.random((frames, n)) < 0.01] = np.nan
    past[rng.random((frames, n)) < 0.01] = np.nan
    return boxes, past


def loop_relations(boxes: np.ndarray, past: np.ndarray, mode: str = "kit") -> np.ndarray:
    """The straightforward implementation: for each frame, for each pair i < j, apply the rule table."""
    conv = vocab.CONVERSE
    rid = vocab.RELATION_ID
    out = np.zeros((*boxes.shape[:-1], boxes.shape[-2], 15), dtype=bool)

    def coll(a, b):
        return a[0] <= b[1] and a[1] >= b[0] and a[2] <= b[3] and a[3] >= b[2] and a[4] <= b[5] and a[5] >= b[4]

    def inside(s, o):
        return o[0] < s[0] and s[1] < o[1] and o[4] < s[4] and s[5] < o[5] and o[2] < s[2] and s[2] <= o[3]

    def kit_surround(s, o):
        return o[0] > s[0] and s[1] > o[1] and o[4] > s[4] and s[5] > o[5] and o[2] > s[3] and s[3] >= o[3]

    def centre(b):
        return ((b[0] + b[1]) * 0.5, (b[2] + b[3]) * 0.5, (b[4] + b[5]) * 0.5)

    def dist(a, b):
        dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
        return math.sqrt(dx * dx + dy * dy + dz * dz)

    for f, (frame, frame_past) in enumerate(zip(boxes.tolist(), past.tolist())):
        n = len(frame)
        ok = [not any(math.isnan(v) for v in b) for b in frame]
        past_ok = [ok[k] and not any(math.isnan(v) for v in frame_past[k]) for k in range(n)]
        for i in range(n):
            for j in range(i + 1, n):
                if not (ok[i] and ok[j]):
                    continue
                s, o = frame[i], frame[j]
                found = []
                if coll(s, o):
                    found.append("contact")
                if s[1] < o[0]:
                    found.append("left of")
                elif s[0] > o[1]:
                    found.append("right of")
                if s[3] < o[2]:
                    found.append("below")
                elif s[2] > o[3]:
                    found.append("above")
                if s[5] < o[4]:
                    found.append("behind of")
                elif s[4] > o[5]:
                    found.append("in front of")
                if inside(s, o):
                    found.append("inside")
                elif kit_surround(s, o) if mode == "kit" else inside(o, s):
                    found.append("surround")
                if past_ok[i] and past_ok[j]:
                    ps, po = frame_past[i], frame_past[j]
                    now, before = coll(s, o), coll(ps, po)
                    si = dist(centre(s), centre(ps)) < ZETA / 2
                    sj = dist(centre(o), centre(po)) < ZETA / 2
                    if now and before:
                        if si == sj:
                            found.append("moving together" if si == (mode == "kit") else "halting together")
                        else:
                            found.append("fixed moving together")
                    elif not now and not before:
                        delta = dist(centre(s), centre(o)) - dist(centre(ps), centre(po))
                        found.append("getting close" if delta < -ZETA else "moving apart" if delta > ZETA else "stable")
                for name in found:
                    out[f, i, j, rid[name]] = True
                    out[f, j, i, conv[rid[name]]] = True
    if mode == "kit":
        out[..., rid["inside"]] = False
    return out


def _record(benchmark, frames: int) -> None:
    if benchmark.disabled or benchmark.stats is None:
        return
    best = benchmark.stats.stats.min
    benchmark.extra_info["frames"] = frames
    benchmark.extra_info["objects"] = OBJECTS
    benchmark.extra_info["frames_per_s"] = round(frames / best)
    benchmark.extra_info["frames_per_s_mean"] = round(frames / benchmark.stats.stats.mean)
    rate = f"{frames / best:,.0f} frames/s best, {frames / benchmark.stats.stats.mean:,.0f} mean"
    print(f"\n{benchmark.name}: {frames} frames x {OBJECTS} objects, best {best * 1e3:.2f} ms, {rate}")


@pytest.fixture(scope="module")
def scene() -> tuple[np.ndarray, np.ndarray]:
    return table_scene(FRAMES)


@pytest.mark.parametrize("mode", MODES)
def test_bench_compute_relations(benchmark, scene, mode):
    boxes, past = scene
    rel = benchmark(compute_relations, boxes, past, mode=mode)
    assert rel.shape == (FRAMES, OBJECTS, OBJECTS, 15)
    # the scene exercises the relations (not an empty benchmark) and agrees with the loop on its first frames
    per_relation = rel.sum(axis=(0, 1, 2))
    for name in ("contact", "left of", "behind of", "fixed moving together", "getting close", "stable"):
        assert per_relation[vocab.RELATION_ID[name]] > 0, name
    np.testing.assert_array_equal(rel[:LOOP_FRAMES], loop_relations(boxes[:LOOP_FRAMES], past[:LOOP_FRAMES], mode))
    _record(benchmark, FRAMES)


@pytest.mark.parametrize("mode", MODES)
def test_bench_straightforward_loop(benchmark, scene, mode):
    boxes, past = scene[0][:LOOP_FRAMES], scene[1][:LOOP_FRAMES]
    rel = benchmark(loop_relations, boxes, past, mode)
    assert rel.shape == (LOOP_FRAMES, OBJECTS, OBJECTS, 15) and rel.any()
    _record(benchmark, LOOP_FRAMES)
