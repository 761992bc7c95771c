"""Measure generating a simulated dataset in memory (time, peak memory) and, optionally, writing its KIT tree.

    python -m bimanual_bench.sim.bench                          # bimacs-sim-v1 in memory, 1 process
    python -m bimanual_bench.sim.bench --processes 2            # the same on 2 cores
    python -m bimanual_bench.sim.bench --write /tmp/bimacs-sim  # also time writing the KIT tree (must not exist)

Peak memory is the process's peak resident set size (``ru_maxrss``; with ``--processes`` > 1 the larger of the
parent's and the biggest worker's), interpreter and libraries included; the recordings' own arrays are reported
beside it. Acceptance: bimacs-sim-v1 in <= 60 s and <= 2 GB on 2 cores; its KIT tree in <= 10 min.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time

from ..recording import Recording
from ..registry import DEFAULT_DATASET


def recording_bytes(rec: Recording) -> int:
    """Bytes held by a recording's arrays."""
    arrays = (
        rec.frame_offsets,
        rec.class_ids,
        rec.instance_ids,
        rec.boxes,
        rec.past_boxes,
        rec.certainties,
        rec.detector_class,
        rec.colours,
        rec.relations,
        rec.labels,
    )
    return int(sum(a.nbytes for a in arrays if a is not None))


def _peak_rss_mb() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0  # KiB on Linux


def measure(dataset_id: str = DEFAULT_DATASET, *, processes: int = 1, seed: int | None = None) -> dict:
    """Generate a dataset in memory and return the figures (seconds, frames, peak RSS, array bytes)."""
    from .generate import generate_dataset

    before = _peak_rss_mb()
    start = time.perf_counter()
    recs = generate_dataset(dataset_id, seed=seed, processes=processes)
    seconds = time.perf_counter() - start
    frames = sum(r.num_frames for r in recs)
    return {
        "dataset": dataset_id,
        "processes": processes,
        "recordings": len(recs),
        "frames": frames,
        "frames_15fps_recordings": sum(r.fps == 15 for r in recs),
        "mean_frames": round(frames / len(recs), 1),
        "mean_instances_per_frame": round(sum(int(r.frame_offsets[-1]) for r in recs) / frames, 2),
        "seconds": round(seconds, 2),
        "peak_rss_mb_before": round(before, 1),
        "peak_rss_mb": round(_peak_rss_mb(), 1),
        "arrays_mb": round(sum(recording_bytes(r) for r in recs) / 2**20, 1),
    }


def measure_write(out: str, dataset_id: str = DEFAULT_DATASET, *, processes: int | None = None) -> dict:
    """Write a dataset's KIT tree at ``out`` and return the seconds it took and the files written."""
    import os

    from .writer import generate_kit_tree

    start = time.perf_counter()
    path = generate_kit_tree(out, dataset_id, processes=processes, progress=True)
    seconds = time.perf_counter() - start
    files = 0
    size = 0
    for dirpath, _, names in os.walk(path):
        files += len(names)
        size += sum(os.path.getsize(os.path.join(dirpath, n)) for n in names)
    return {"write_seconds": round(seconds, 1), "files": files, "size_mb": round(size / 2**20, 1), "out": str(path)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default=DEFAULT_DATASET)
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--write", metavar="DIR", default=None, help="also write the KIT tree there and time it")
    ap.add_argument("--write-processes", type=int, default=None, help="processes for --write (default: one per core)")
    args = ap.parse_args(argv)
    out = measure(args.dataset, processes=args.processes, seed=args.seed)
    if args.write:
        out.update(measure_write(args.write, args.dataset, processes=args.write_processes))
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
