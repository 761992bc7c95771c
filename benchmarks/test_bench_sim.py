"""Simulator speed: a few recordings by default; the whole of bimacs-sim-v1 on request.

    python -m pytest benchmarks/test_bench_sim.py --benchmark-enable          # a few recordings, timed
    BIMANUAL_BENCH_SIM_FULL=1 python -m pytest benchmarks/test_bench_sim.py   # + all 540 in memory (<= 60 s, 2 GB)
    python -m bimanual_bench.sim.bench [--processes 2] [--write DIR]         # the same figures as JSON

The repository's pytest configuration disables benchmarking by default, so each benchmark then runs once as a test.
"""

from __future__ import annotations

import os

import pytest

from bimanual_bench.sim import simulate

KEYS = ("subject_2/task_1_k_cooking/take_0", "subject_1/task_9_w_sawing/take_0", "subject_6/task_5_k_cereals/take_3")


def _few():
    return [simulate(k, seed=20200) for k in KEYS]


def test_generate_a_few_recordings(benchmark):
    recs = benchmark(_few)
    assert [r.key for r in recs] == list(KEYS)
    assert sum(r.num_frames for r in recs) > 800


def test_write_one_recording(benchmark, tmp_path):
    from bimanual_bench.kit import write_recording

    rec = simulate(KEYS[1], seed=20200)
    counter = iter(range(10**6))
    paths = benchmark(lambda: write_recording(tmp_path / str(next(counter)), rec))
    assert len(paths) == 2 * rec.num_frames + 3


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("BIMANUAL_BENCH_SIM_FULL"), reason="set BIMANUAL_BENCH_SIM_FULL=1")
def test_full_dataset_in_memory_within_budget():
    from bimanual_bench.sim.bench import measure

    figures = measure("bimacs-sim-v1", processes=min(2, os.cpu_count() or 1))
    print(figures)
    assert figures["recordings"] == 540
    assert figures["seconds"] <= 60
    assert figures["peak_rss_mb"] <= 2048
