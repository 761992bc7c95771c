"""Test-wide setup (tests and benchmarks): every session gets its own, initially empty dataset cache, and no test
module leaves the process's global state changed for the modules after it.

Tests never read or write the user's cache (``~/.cache/bimanual-bench``), and a dataset a test loads is always
generated (or read) afresh once per session, so the build path is exercised every time. Test modules share a process
(all of them serially, a share each under pytest-xdist), so a module whose patches outlive it (a session-scoped
fixture that drops the registry's pins or moves the cache) changes what later modules load; the teardown check below
fails the module's last test instead.
"""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    # A pytest-xdist worker shares the cores with the others: one intra-op thread each (torch reads this at import,
    # which comes later), not every worker a thread per core. Tests that time or set threads set them themselves.
    os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402

from bimanual_bench import registry  # noqa: E402
from bimanual_bench.cache import CACHE_ENV  # noqa: E402

_SESSION_CACHE: list[str] = []
_PINS = {dataset_id: spec.content_hash for dataset_id, spec in registry.SPECS.items()}


@pytest.fixture(scope="session", autouse=True)
def _session_cache(tmp_path_factory):
    """Point ``$BIMANUAL_BENCH_CACHE`` at a session temp folder for the whole session."""
    before = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("bimanual-bench-cache"))
    _SESSION_CACHE.append(os.environ[CACHE_ENV])
    yield os.environ[CACHE_ENV]
    if before is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = before


def leaked_state() -> list[str]:
    """What differs from the session's start: the registry's content-hash pins and the dataset cache folder."""
    leaks = []
    pins = {dataset_id: spec.content_hash for dataset_id, spec in registry.SPECS.items()}
    if pins != _PINS:
        changed = sorted(k for k in pins.keys() | _PINS.keys() if pins.get(k) != _PINS.get(k))
        leaks.append(f"the registry's content-hash pins of {', '.join(changed)}")
    if _SESSION_CACHE and os.environ.get(CACHE_ENV) != _SESSION_CACHE[-1]:
        leaks.append(f"${CACHE_ENV} ({os.environ.get(CACHE_ENV)!r}, the session's is {_SESSION_CACHE[-1]!r})")
    return leaks


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item, nextitem):
    """After a module's last test (its module fixtures torn down): nothing it patched may outlive it."""
    result = yield
    if nextitem is not None and nextitem.module is not item.module:
        leaks = leaked_state()
        if leaks:
            raise RuntimeError(
                f"{item.module.__name__} left changed for the test modules after it: {'; '.join(leaks)} "
                "(a fixture's patches must end with the module that made them)"
            )
    return result
