"""``bimanual-bench --version``: the package version, as pyproject.toml states it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from builders import REPO

import bimanual_bench


def test_version_prints_the_package_version():
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run(
        [sys.executable, "-m", "bimanual_bench.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
        env=env,
        timeout=120,
    ).stdout
    version = re.search(r'^version = "([^"]+)"$', (REPO / "pyproject.toml").read_text(), re.MULTILINE).group(1)
    assert out == f"bimanual-bench {version}\n"
    assert bimanual_bench.__version__ == version
