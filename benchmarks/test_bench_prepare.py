"""``bimanual-bench prepare`` throughput (JSON frame files per second) and peak memory.

    python -m pytest benchmarks/test_bench_prepare.py                      # a small generated tree, once
    python -m pytest benchmarks/test_bench_prepare.py --benchmark-enable   # + timed repeats on it
    BIMANUAL_BENCH_PREPARE_FULL=DIR python -m pytest benchmarks/test_bench_prepare.py --benchmark-enable -s
        # + the full-size simulated tree (540 recordings, ~440k JSON files), written to DIR with
        #   'bimanual-bench sim generate' unless DIR already holds it; prints the figures as JSON

Throughput and peak memory are measured in a fresh subprocess (its peak RSS, so nothing this test process
allocated counts), with a cache folder of its own. The issue's budget: peak memory <= 4 GB on the full dataset.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bimanual_bench import sim

KEYS = ("subject_1/task_9_w_sawing/take_0", "subject_2/task_3_k_pouring/take_1", "subject_3/task_6_w_hard_drive/take_7")
FULL_ENV = "BIMANUAL_BENCH_PREPARE_FULL"

_CHILD = r"""
import json, sys, time
from bimanual_bench.data import prepare


def peak_rss_mb():
    # VmHWM of this process's own memory map: ru_maxrss would carry the forking parent's size across exec.
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024)

start = time.perf_counter()
report, dataset = prepare(sys.argv[1], progress=False, force=True)
seconds = time.perf_counter() - start
modalities = ("3d_objects", "spatial_relations")
files = sum(sum(r.files.get(m, 0) for m in modalities) for r in report.recordings if r.included)
print(json.dumps({
    "recordings": len(dataset), "frames": int(dataset.num_frames.sum()), "json_files": files,
    "seconds": round(seconds, 2), "json_files_per_s": round(files / seconds),
    "peak_rss_mb": peak_rss_mb(),
}))
"""


def measure_prepare(root: Path, cache_dir: Path) -> dict:
    """Prepare ``root`` in a fresh process: recordings, frames, JSON files, seconds, files/s and peak RSS (MB)."""
    env = {**os.environ, "BIMANUAL_BENCH_CACHE": str(cache_dir)}
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(root)], env=env, check=True, capture_output=True, text=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def small_tree(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench-prepare") / "kit"
    sim.generate_kit_tree(out, "bimacs-sim-v1", keys=KEYS, processes=1)
    return out


def test_prepare_small_tree(small_tree, tmp_path, benchmark, monkeypatch):
    from bimanual_bench.data import prepare

    monkeypatch.setenv("BIMANUAL_BENCH_CACHE", str(tmp_path / "cache"))
    report, dataset = benchmark.pedantic(
        lambda: prepare(small_tree, progress=False, force=True), rounds=3, iterations=1
    )
    assert sorted(dataset.keys) == sorted(KEYS)
    figures = measure_prepare(small_tree, tmp_path / "cache-child")
    print(json.dumps(figures))
    assert figures["json_files"] == 2 * figures["frames"] and figures["recordings"] == 3
    assert figures["peak_rss_mb"] <= 1024


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get(FULL_ENV), reason=f"set {FULL_ENV}=DIR")
def test_prepare_full_size_simulated_tree(tmp_path):
    root = Path(os.environ[FULL_ENV])
    if not (root / "bimacs_derived_data").is_dir():
        subprocess.run(
            [sys.executable, "-m", "bimanual_bench.cli", "sim", "generate", "--out", str(root), "--quiet"],
            check=True,
        )
    figures = measure_prepare(root, tmp_path / "cache")
    print(json.dumps(figures))
    assert figures["recordings"] == 540
    assert figures["peak_rss_mb"] <= 4096
