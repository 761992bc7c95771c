#!/usr/bin/env python3
"""Run the benchmark suite (or read a pytest-benchmark JSON) and print its results as a Markdown table.

The benchmark table of docs/performance.md is this tool's output::

    python tools/benchmark_table.py                          # runs: python -m pytest benchmarks --benchmark-enable
                                                             #       --benchmark-json=FILE -q, then prints the table
    python tools/benchmark_table.py benchmarks/test_bench_inference.py --save bench.json   # some files; keep JSON
    python tools/benchmark_table.py --json bench.json        # the table of an earlier run

Columns: the benchmark, its median time per round, its throughput (what the benchmark records in ``extra_info``:
``frames_per_s``, ``samples_per_s``, ``steps_per_s``, …; else calls per second from the median) and its ratio against
the straightforward implementation where it has one: ``ratio_vs_straightforward`` when the benchmark records it,
else, for a benchmark of a file that also has a benchmark named ``…straightforward…`` with the same parameters, the
ratio of their per-unit medians (units: ``extra_info`` ``frames`` or ``samples``). Under the table: the machine
(CPU model from ``/proc/cpuinfo``, cores, torch version: of the machine the tool runs on; run it where the JSON was
made) and the command. Measure on a quiet machine: only ratios measured in the same run carry from machine to machine.

The run sets ``OMP_WAIT_POLICY=PASSIVE`` (unless set otherwise), as ``bimanual-bench-baselines`` does: with OpenMP's
default spin-waiting, two torch threads on a machine whose cores are busy with other work were measured up to 30x
slower on the graph network's one-frame inference (2.2 s instead of 81 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

RATE_KEYS = ("frames_per_s", "samples_per_s", "steps_per_s", "windowed_steps_per_s", "relations_per_s")


def run_benchmarks(paths: list[str], json_path: Path) -> tuple[str, int]:
    """Run ``paths`` with benchmarks enabled, writing pytest-benchmark's JSON to ``json_path``.

    Returns the command (as docs/performance.md shows it) and pytest's exit status. pytest's own output goes to
    stderr, so that standard output is the table alone (``> bench.md``).
    """
    cmd = [sys.executable, "-m", "pytest", *paths, "--benchmark-enable", f"--benchmark-json={json_path}", "-q"]
    env = {**os.environ, "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "PASSIVE")}
    status = subprocess.run(cmd, env=env, stdout=sys.stderr).returncode
    command = " ".join(["python", *cmd[1:-2], "--benchmark-json=FILE", "-q"])
    return f"OMP_WAIT_POLICY={env['OMP_WAIT_POLICY']} {command}", status


def _format_time(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds * 1e9:.3g} ns"


def _format_rate(value: float, unit: str) -> str:
    return f"{value:,.0f} {unit}" if value >= 100 else f"{value:.3g} {unit}"


def _split(fullname: str) -> tuple[str, str, str]:
    """``(file, test name without parameters, parameters)`` of a pytest node id."""
    path, _, test = fullname.partition("::")
    match = re.fullmatch(r"([^\[]*)(\[.*\])?", test)
    return Path(path).name, match.group(1), match.group(2) or ""


def rows(data: dict) -> list[dict]:
    """One row per benchmark of a pytest-benchmark JSON: name, median, throughput and ratio (or None)."""
    benches = data.get("benchmarks", [])
    per_unit = {}
    for b in benches:
        units = b.get("extra_info", {}).get("frames") or b.get("extra_info", {}).get("samples") or 1
        per_unit[b["fullname"]] = b["stats"]["median"] / units
    out = []
    for b in benches:
        info, median = b.get("extra_info", {}), b["stats"]["median"]
        file, test, params = _split(b["fullname"])
        rate = next(((k, info[k]) for k in RATE_KEYS if isinstance(info.get(k), int | float)), None)
        throughput = (
            _format_rate(rate[1], rate[0].removesuffix("_per_s") + "/s")
            if rate
            else _format_rate(1.0 / median, "ops/s")
        )
        ratio = info.get("ratio_vs_straightforward")
        if ratio is None and "straightforward" not in test:
            base = [
                c["fullname"]
                for c in benches
                if "straightforward" in _split(c["fullname"])[1]
                and _split(c["fullname"])[0] == file
                and _split(c["fullname"])[2] == params
            ]
            if len(base) == 1:
                ratio = per_unit[base[0]] / per_unit[b["fullname"]]
        out.append(
            {
                "benchmark": f"{file}::{test}{params}",
                "median": _format_time(median),
                "throughput": throughput,
                "ratio": None if ratio is None else f"{ratio:.2f}x",
            }
        )
    return out


def machine() -> str:
    """CPU model, logical cores and torch version of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import torch

        version = f"torch {torch.__version__}"
    except ImportError:
        version = "torch not installed"
    return f"{cpu}, {os.cpu_count()} cores, {version}, Python {platform.python_version()}"


def table(data: dict, command: str | None = None) -> str:
    """The Markdown table of a pytest-benchmark JSON, then the machine and the command lines."""
    lines = [
        "| benchmark | median | throughput | vs straightforward |",
        "|---|---:|---:|---:|",
    ]
    for r in rows(data):
        lines.append(f"| `{r['benchmark']}` | {r['median']} | {r['throughput']} | {r['ratio'] or ''} |")
    lines += ["", f"Machine: {machine()}."]
    if data.get("datetime"):
        lines[-1] += f" Run {data['datetime'][:19].replace('T', ' ')} UTC."
    if command:
        lines.append(f"Command: `{command}`")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    p.add_argument("paths", nargs="*", default=["benchmarks"], help="benchmark files or folders (default: benchmarks)")
    p.add_argument("--json", type=Path, default=None, help="read this pytest-benchmark JSON instead of running")
    p.add_argument("--save", type=Path, default=None, help="keep the JSON of the run here")
    args = p.parse_args(argv)
    if args.json is not None:
        print(table(json.loads(args.json.read_text())))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        path = args.save or Path(tmp) / "benchmarks.json"
        command, status = run_benchmarks(args.paths, path)
        if not path.exists():
            print(f"benchmark_table: pytest exited with status {status} and wrote no JSON", file=sys.stderr)
            return status or 1
        print(table(json.loads(path.read_text()), command))
    if status:
        print(f"\nbenchmark_table: pytest exited with status {status}: some benchmarks failed", file=sys.stderr)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
