"""Fixtures shared by the tests: the hand-made tiny dataset and the shipped mini dataset.

``tests/`` is on ``sys.path`` for every test (pytest's rootdir-based imports put a conftest's folder there), so test
modules import their helpers as ``from builders import ...``.
"""

from __future__ import annotations

import pytest
from builders import PRELOADED, tiny_dataset

import bimanual_bench


@pytest.fixture(scope="module")
def tiny():
    """A small Dataset of random recordings of all six subjects (``builders.tiny_dataset``)."""
    return tiny_dataset()


@pytest.fixture(scope="session")
def sim_mini():
    """The shipped ``bimacs-sim-mini-v1``, generated into the session's cache once (or ``builders.PRELOADED``'s)."""
    if "sim_mini" in PRELOADED:
        return PRELOADED["sim_mini"]
    return bimanual_bench.load_dataset("bimacs-sim-mini-v1", progress=False)
