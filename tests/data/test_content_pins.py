"""The registry pins each simulated dataset's content hash (issue 26, item 8): the generator must still make it, and
a cache that does not hash to it (labels edited and the hash recomputed) is rebuilt, never used.

The full datasets (540 recordings: about 8 s and 0.5 GB each) are regenerated in a ``slow`` test (CI runs it);
the fast tests check the mini dataset, and ``bimacs-sim-v1``'s pin against the content hash every committed
leaderboard entry was scored on (``meta.json``).
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from bimanual_bench import cache, data, load_dataset, sim
from bimanual_bench.cache import CACHE_ENV
from bimanual_bench.registry import SIM_DATASETS, SPECS, DatasetError, DatasetSpec, SimParameters

MINI = "bimacs-sim-mini-v1"
MINI_HASH = "f117fe86491dcac0304b652025949b6f676a58faa1f34a79044e55d39c685443"
LEADERBOARDS = Path(__file__).resolve().parents[2] / "leaderboards"


def test_the_generator_still_makes_the_pinned_mini_dataset(sim_mini):
    assert SPECS[MINI].content_hash == MINI_HASH
    assert sim_mini.content_hash == MINI_HASH  # generated afresh into this session's empty cache


def test_the_full_dataset_pin_is_what_the_committed_entries_were_scored_on():
    pinned = {i: SPECS[i].content_hash for i in SIM_DATASETS if SPECS[i].content_hash}
    assert set(pinned) >= {"bimacs-sim-v1", MINI}
    metas = [p for p in sorted(LEADERBOARDS.glob("*/*/meta.json")) if p.parent.parent.name in pinned]
    assert len(metas) >= 10  # the v1 entries (an id without a pin has nothing to check here)
    for path in metas:
        meta = json.loads(path.read_text())
        assert meta["content_hash"] == pinned[meta["dataset"]], path


@pytest.mark.slow
@pytest.mark.parametrize("dataset_id", ["bimacs-sim-v1", "bimacs-sim-clean-v1"])
def test_the_generator_still_makes_the_pinned_full_datasets(dataset_id):
    recordings = sim.generate_dataset(dataset_id, progress=False)  # no cache: generated here
    assert len(recordings) == 540
    assert cache.content_hash(*cache.pack(recordings)) == SPECS[dataset_id].content_hash


@pytest.fixture
def own_cache(tmp_path, monkeypatch, sim_mini):
    """An empty cache of this test; "generating" the mini dataset hands back the session's copy (no minutes)."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(data, "_build", lambda name, progress: (list(sim_mini.recordings), data._expected(name)))
    return tmp_path / "cache"


def test_a_cache_edited_with_its_hash_recomputed_is_rebuilt(own_cache, sim_mini):
    first = sim_mini[sim_mini.keys[0]]
    zeroed = dataclasses.replace(first, labels=np.zeros_like(first.labels))
    path = own_cache / f"{MINI}.npz"
    forged = cache.write(path, [zeroed, *sim_mini.recordings[1:]], extra=data._expected(MINI))
    assert forged != MINI_HASH  # a consistent file: cache.read alone accepts it
    with pytest.warns(UserWarning, match=rf"rebuilding the cache: {path}: content hash {forged[:16]}…, but "
                      rf"bimanual_bench/registry.py pins {MINI_HASH[:16]}… for {MINI}"):  # fmt: skip
        loaded = load_dataset(MINI, progress=False)
    assert loaded.content_hash == MINI_HASH
    assert np.array_equal(loaded[first.key].labels, first.labels)
    assert cache.read(path)[1] == MINI_HASH  # the forged file was replaced
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_dataset(MINI, progress=False).content_hash == MINI_HASH  # and is used from now on


def test_a_generator_that_no_longer_makes_the_pin_is_an_error(own_cache, monkeypatch):
    other = "0" * 64
    monkeypatch.setitem(SPECS, MINI, dataclasses.replace(SPECS[MINI], content_hash=other))
    with pytest.raises(DatasetError, match=rf"{MINI}: the generator made content hash {MINI_HASH[:16]}…, but "
                       rf"bimanual_bench/registry.py pins {other[:16]}…"):  # fmt: skip
        load_dataset(MINI, progress=False)
    assert not (own_cache / f"{MINI}.npz").exists()  # nothing cached


@pytest.mark.parametrize("bad", ["F" * 64, "0" * 63, 7])
def test_a_pin_is_64_lower_case_hex_digits_of_a_simulated_id(bad):
    with pytest.raises(ValueError, match="content_hash pins a simulated dataset"):
        DatasetSpec("x", "sim", None, "x", sim=SimParameters(seed=1, noise="default"), content_hash=bad)
    with pytest.raises(ValueError, match="content_hash pins a simulated dataset"):
        DatasetSpec("x", "kit", None, "x", content_hash="0" * 64)
