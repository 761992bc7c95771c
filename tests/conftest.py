"""Fixtures shared by the tests: the hand-made tiny dataset and the shipped mini dataset.

``tests/`` is on ``sys.path`` for every test (pytest's rootdir-based imports put a conftest's folder there), so test
modules import their helpers as ``from builders import ...``.
"""

from __future__ import annotations

import pytest
from builders import tiny_dataset

import bimanual_bench

PRELOADED: dict[str, object] = {}
"""Session fixtures' values made once for many sessions: ``tools/mutate.py``'s fork server fills ``sim_mini`` before
it forks a pytest session per mutant (each would otherwise generate the mini dataset again, ~5 s). Empty otherwise."""


@pytest.fixture(scope="module")
def tiny():
    """A small Dataset of random recordings of all six subjects (``builders.tiny_dataset``)."""
    return tiny_dataset()


@pytest.fixture(scope="session")
def sim_mini():
    """The shipped ``bimacs-sim-mini-v1``, generated into the session's cache once (or :data:`PRELOADED`'s)."""
    if "sim_mini" in PRELOADED:
        return PRELOADED["sim_mini"]
    return bimanual_bench.load_dataset("bimacs-sim-mini-v1", progress=False)
