"""Test-wide setup (tests and benchmarks): every session gets its own, initially empty dataset cache.

Tests never read or write the user's cache (``~/.cache/bimanual-bench``), and a dataset a test loads is always
generated (or read) afresh once per session, so the build path is exercised every time.
"""

from __future__ import annotations

import os

import pytest

from bimanual_bench.cache import CACHE_ENV


@pytest.fixture(scope="session", autouse=True)
def _session_cache(tmp_path_factory):
    """Point ``$BIMANUAL_BENCH_CACHE`` at a session temp folder for the whole session."""
    before = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("bimanual-bench-cache"))
    yield os.environ[CACHE_ENV]
    if before is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = before
