"""The examples of examples/ run as written (each as ``python examples/<name>.py``) and print their score line."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = {
    "sklearn_classifier": r"sklearn fold 1: top-1 macro F1 (0\.\d{3}|1\.000), top-3 (0\.\d{3}|1\.000)",
    "pyg_gine": r"pyg-gine fold 1: top-1 macro F1 (0\.\d{3}|1\.000)",
    "submission": r"submitted sklearn-example: top-1 macro F1 (0\.\d{3}|1\.000)",
}
NEEDS = {"pyg_gine": "torch_geometric"}


def test_every_example_is_tested():
    assert sorted(p.stem for p in (REPO / "examples").glob("*.py")) == sorted(EXAMPLES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_example_runs_and_prints_its_score(name):
    if name in NEEDS and importlib.util.find_spec(NEEDS[name]) is None:
        pytest.skip(f"examples/{name}.py needs {NEEDS[name]} (the [pyg] extra)")
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    run = subprocess.run(
        [sys.executable, f"examples/{name}.py"], cwd=REPO, env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-4000:]
    lines = run.stdout.strip().splitlines()
    assert lines and re.fullmatch(EXAMPLES[name], lines[-1]), run.stdout[-2000:]
    score = float(re.search(r"top-1 macro F1 ([0-9.]+)", lines[-1]).group(1))
    assert score > 0.2, f"examples/{name}.py: top-1 macro F1 {score} (chance is ~0.07)"
