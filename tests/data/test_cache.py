"""The array cache: lossless, atomic, and never silently used when damaged, stale or foreign."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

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


@pytest.mark.parametrize("header", [[], None, 3, "text", {"format_version": 1, "extra": [], "recordings": []}])
def test_header_of_the_wrong_json_type_is_a_cache_error(tmp_path, recordings, header):
    """A header that is valid JSON but not the object the writer makes is a CacheError (the caller rebuilds), not
    an AttributeError."""
    path = tmp_path / "d.npz"
    cache.write(path, recordings)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "header"}
    np.savez(path, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)
    with pytest.raises(cache.CacheError, match="cache header"):
        cache.read(path, expect={"dataset": "x"})


def test_a_mismatch_names_the_field(tmp_path, recordings):
    path = tmp_path / "d.npz"
    cache.write(path, recordings, extra={"fingerprint": "a"})
    with pytest.raises(cache.CacheMismatchError) as info:
        cache.read(path, expect={"fingerprint": "b"})
    assert (info.value.field, info.value.found, info.value.expected) == ("fingerprint", "a", "b")


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "c"))
    assert cache.cache_dir() == tmp_path / "c"
    monkeypatch.delenv(cache.CACHE_ENV)
    assert cache.cache_dir().name == "bimanual-bench"


# --- temporary files of killed and of concurrent writers ----------------------------------------------------------


def _temps(folder):
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


CHILD = textwrap.dedent(
    """
    import os, signal, sys
    from pathlib import Path
    import numpy as np
    from bimanual_bench import cache
    from builders import tiny_dataset

    path, mode = Path(sys.argv[1]), sys.argv[2]
    real = np.savez

    def savez(fh, **arrays):
        fh.write(b"PK partial")
        fh.flush()
        if mode == "kill":
            os.kill(os.getpid(), signal.SIGKILL)  # no cleanup runs: the temporary file stays behind
        print("writing", flush=True)
        sys.stdin.readline()  # wait until the parent has written the same file
        fh.seek(0)
        fh.truncate()
        real(fh, **arrays)

    np.savez = savez
    cache.write(path, tiny_dataset(subjects=(1,), takes=(0,)).recordings, extra={"by": "child"})
    print("done", flush=True)
    """
)


def _child(path, mode):
    tests = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.getcwd(), tests, os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), mode],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )


@pytest.mark.skipif(os.name == "nt", reason="SIGKILL")
def test_cache_write_removes_the_orphan_of_a_killed_writer(tmp_path):
    path = tmp_path / "d.npz"
    child = _child(path, "kill")
    child.communicate(timeout=120)
    assert child.returncode == -signal.SIGKILL
    (orphan,) = (p for p in tmp_path.iterdir() if ".tmp" in p.name)  # the killed write's temporary file
    a_while_ago = time.time() - 120
    os.utime(orphan, (a_while_ago, a_while_ago))  # the next write comes later (atomic.PID_GRACE_SECONDS)
    cache.write(path, tiny_dataset(subjects=(1,), takes=(0,)).recordings)
    assert _temps(tmp_path) == []
    cache.read(path)


@pytest.mark.skipif(os.name == "nt", reason="liveness is not checked on Windows")
def test_cache_write_keeps_the_temporary_file_of_a_concurrent_build(tmp_path):
    path = tmp_path / "d.npz"
    child = _child(path, "wait")
    assert child.stdout.readline() == "writing\n"  # the child is mid-write
    cache.write(path, tiny_dataset(subjects=(1, 2), takes=(0,)).recordings, extra={"by": "parent"})
    assert len(_temps(tmp_path)) == 1  # the child's, still being written
    out, _ = child.communicate("go\n", timeout=120)
    assert child.returncode == 0 and out == "done\n"  # its rename found its file
    assert _temps(tmp_path) == []
    _, _, extra = cache.read(path)  # a whole file, the last writer's
    assert extra == {"by": "child"}
