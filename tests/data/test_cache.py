"""The array cache: lossless, atomic, and never silently used when damaged, stale or foreign."""

from __future__ import annotations

import numpy as np
import pytest
from builders import tiny_dataset

from bimanual_bench import cache


@pytest.fixture(scope="module")
def recordings():
    return tiny_dataset(subjects=(1, 2), takes=(0,)).recordings


def test_round_trip_is_lossless(tmp_path, recordings):
    path = tmp_path / "d.npz"
    digest = cache.write(path, recordings, extra={"dataset": "x"})
    back, digest2, extra = cache.read(path, expect={"dataset": "x"})
    assert digest == digest2 and len(digest) == 64 and extra == {"dataset": "x"}
    assert len(back) == len(recordings)
    assert all(a.equals(b) for a, b in zip(recordings, back))
    assert not list(tmp_path.glob("*.tmp"))  # the temporary file was renamed


def test_hash_depends_on_content(tmp_path, recordings):
    a = cache.write(tmp_path / "a.npz", recordings)
    b = cache.write(tmp_path / "b.npz", recordings[:-1])
    assert a != b
    assert cache.write(tmp_path / "c.npz", recordings) == a


def test_truncated_file_is_detected(tmp_path, recordings):
    path = tmp_path / "d.npz"
    cache.write(path, recordings)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(cache.CacheError, match="unreadable cache file"):
        cache.read(path)


def test_corrupted_array_is_detected(tmp_path, recordings):
    path = tmp_path / "d.npz"
    cache.write(path, recordings)
    arrays, header = cache.pack(recordings)
    header["extra"] = {}
    header["content_hash"] = cache.content_hash(arrays, header)
    arrays["boxes"] = arrays["boxes"] + np.float64(1e-9)  # same shapes, different content, stale hash
    import json

    np.savez(path, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)
    with pytest.raises(cache.CacheError, match="content hash mismatch"):
        cache.read(path)


def test_stale_or_foreign_cache_is_rejected(tmp_path, recordings):
    path = tmp_path / "d.npz"
    cache.write(path, recordings, extra={"dataset": "bimacs-sim-v1", "generator": 1})
    with pytest.raises(cache.CacheError, match="generator=1"):
        cache.read(path, expect={"dataset": "bimacs-sim-v1", "generator": 2})
    with pytest.raises(cache.CacheError, match="dataset="):
        cache.read(path, expect={"dataset": "bimacs-sim-mini-v1"})


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "c"))
    assert cache.cache_dir() == tmp_path / "c"
    monkeypatch.delenv(cache.CACHE_ENV)
    assert cache.cache_dir().name == "bimanual-bench"
