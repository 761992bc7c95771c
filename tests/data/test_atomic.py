"""Atomic writes: the whole new file or the old one, no temporary file left, stale ones of killed writers removed."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from bimanual_bench import atomic


def _temps(folder):
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def test_helpers_write_whole_files_and_leave_no_temporary_file(tmp_path):
    path = tmp_path / "sub" / "a.json"
    assert atomic.write_json_atomic(path, {"b": 1, "a": [1, 2]}, sort_keys=True) == path
    assert path.read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": 1\n}\n'
    atomic.write_text_atomic(path, "é\n")
    assert path.read_bytes() == "é\n".encode()
    atomic.write_bytes_atomic(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    with atomic.atomic_write(path, "w") as fh:
        fh.write("text")
    assert path.read_text() == "text"
    with atomic.atomic_path(tmp_path / "fig.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name.startswith(".fig.png.")
        tmp.write_bytes(b"png")
    assert (tmp_path / "fig.png").read_bytes() == b"png"
    assert _temps(tmp_path) == [] and _temps(path.parent) == []


def test_a_new_file_gets_the_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        atomic.write_bytes_atomic(tmp_path / "f", b"x")
    finally:
        os.umask(old)
    assert (tmp_path / "f").stat().st_mode & 0o777 == 0o644  # as open() makes it, not mkstemp's 0600


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary_one(tmp_path):
    path = tmp_path / "a.bin"
    path.write_bytes(b"old")
    for exc in (OSError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), atomic.atomic_write(path) as fh:
            fh.write(b"new, half written")
            raise exc
        assert path.read_bytes() == b"old" and _temps(tmp_path) == []
    with pytest.raises(ValueError, match="mode"), atomic.atomic_write(path, "a"):
        pass


def _orphan(path, pid, host=None, age=2 * atomic.PID_GRACE_SECONDS):
    """A temporary file as a writer of ``pid`` on ``host`` (default: this one) names it, last written ``age`` ago."""
    tmp = path.parent / f".{path.name}.{host or atomic._host()}.{pid}.{os.urandom(4).hex()}.tmp"
    tmp.write_bytes(b"partial")
    os.utime(tmp, (time.time() - age, time.time() - age))
    return tmp


def _dead_pid():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


@pytest.mark.skipif(os.name == "nt", reason="a process's liveness is not checked on Windows (age only)")
def test_clean_stale_removes_temporary_files_of_gone_writers_only(tmp_path):
    path = tmp_path / "d.npz"
    dead = _orphan(path, _dead_pid())
    just_written = _orphan(path, _dead_pid(), age=0)  # within the grace: its writer may be in another pid namespace
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = _orphan(path, sleeper.pid)
        own = _orphan(path, os.getpid())  # another thread of this process may be writing it
        remote = _orphan(path, _dead_pid(), host="another-node")  # its pid says nothing here
        other_target = _orphan(tmp_path / "e.npz", _dead_pid())  # another file's: not this write's business
        old_remote = _orphan(path, 1, host="gone-node")
        legacy = tmp_path / "d.npz.k2j3h4.tmp"  # the name the cache's writer used before this module
        legacy.write_bytes(b"x")
        fresh_legacy = tmp_path / "d.npz.zz99zz.tmp"
        fresh_legacy.write_bytes(b"x")
        day_ago = time.time() - atomic.STALE_SECONDS - 60
        for p in (old_remote, legacy):
            os.utime(p, (day_ago, day_ago))
        assert atomic.stale_temp_files(path) == sorted([dead, old_remote, legacy])
        with pytest.raises(subprocess.TimeoutExpired):  # asking whether the writer runs (signal 0) leaves it running
            sleeper.wait(timeout=0.5)
        atomic.write_bytes_atomic(path, b"new", clean_stale=True)
        assert path.read_bytes() == b"new"
        kept = (just_written, live, own, remote, other_target, fresh_legacy)
        assert _temps(tmp_path) == sorted(p.name for p in kept)
    finally:
        sleeper.kill()
        sleeper.wait()


def test_save_predictions_is_atomic(tmp_path):
    """A write that fails halfway (here: a value that is no score array) keeps the previous file whole."""
    import numpy as np

    from bimanual_bench.predictions import load_predictions, save_predictions

    path = save_predictions(tmp_path / "p.npz", {"a": np.zeros((3, 2, 14), np.float32)})
    with pytest.raises((TypeError, ValueError)):
        save_predictions(path, {"a": np.ones((3, 2, 14)), "b": object()})
    assert set(load_predictions(path)) == {"a"} and _temps(tmp_path) == []


def test_install_folder_puts_the_old_folder_back_when_the_new_one_cannot_be_renamed(tmp_path, monkeypatch):
    target = tmp_path / "tree"
    target.mkdir()
    (target / "old.txt").write_text("old")
    tmp = atomic.new_temp_folder(tmp_path, "tree")
    (tmp / "new.txt").write_text("new")
    real_rename = os.rename

    def rename(src, dst):
        if os.fspath(src) == os.fspath(tmp):  # the second step: the new folder into place
            raise OSError(28, "No space left on device")
        return real_rename(src, dst)

    monkeypatch.setattr(atomic.os, "rename", rename)
    with pytest.raises(OSError, match="No space left"):
        atomic.install_folder(tmp, target, overwrite=True)
    assert (target / "old.txt").read_text() == "old"  # the old tree is where it was, under its own name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["tree", tmp.name])  # no .old-* folder left
    monkeypatch.setattr(atomic.os, "rename", real_rename)
    atomic.install_folder(tmp, target, overwrite=True)
    assert sorted(p.name for p in target.iterdir()) == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["tree"]


def test_the_host_part_of_a_temporary_name_is_safe_and_never_empty(monkeypatch):
    monkeypatch.setattr(atomic.socket, "gethostname", lambda: "node-7.cluster local")
    assert atomic._host() == "node-7_cluster_local"  # letters, digits and '-' kept, the rest '_': no '.' in it
    monkeypatch.setattr(atomic.socket, "gethostname", lambda: "N" * 70)
    assert atomic._host() == "N" * 64
    monkeypatch.setattr(atomic.socket, "gethostname", lambda: "")
    assert atomic._host() == "host"
    name = atomic._temp_name(atomic.Path("d.npz"), ".x")
    host, pid, token, tmp = name[len(".d.npz.") :].split(".")[:4]
    assert (host, pid, tmp, len(token)) == ("host", str(os.getpid()), "tmp", 8)
    assert name.endswith(".tmp.x")


def test_a_writer_is_read_only_from_names_of_this_modules_form():
    prefix = ".d.npz."
    assert atomic._writer(prefix + "h.12.ab.tmp", prefix) == ("h", 12)
    assert atomic._writer(prefix + "h.12.ab.tmp.npz", prefix) == ("h", 12)  # a suffix after .tmp
    for bad in ("h.12.ab", "h.12.ab.txt", "h.x12.ab.tmp", "h.12.tmp"):
        assert atomic._writer(prefix + bad, prefix) is None, bad


@pytest.mark.skipif(os.name == "nt", reason="a process's liveness is not checked on Windows (age only)")
def test_the_age_limits_are_exclusive(tmp_path):
    """A gone writer's file exactly PID_GRACE_SECONDS old, and a foreign one exactly STALE_SECONDS old, stay."""
    path = tmp_path / "d.npz"
    now = time.time()
    at_grace = _orphan(path, _dead_pid())
    past_grace = _orphan(path, _dead_pid())
    at_stale = _orphan(path, 1, host="gone-node")
    past_stale = _orphan(path, 1, host="gone-node")
    for p, age in ((at_grace, atomic.PID_GRACE_SECONDS), (past_grace, atomic.PID_GRACE_SECONDS + 1)):
        os.utime(p, (now - age, now - age))
    for p, age in ((at_stale, atomic.STALE_SECONDS), (past_stale, atomic.STALE_SECONDS + 1)):
        os.utime(p, (now - age, now - age))
    assert atomic.stale_temp_files(path, now=now) == sorted([past_grace, past_stale])
    for p in (at_grace, at_stale):  # the clock moved on since `now`: make these fresh for the cleaner
        os.utime(p)
    assert atomic.clean_stale_temp_files(path) == sorted([past_grace, past_stale])  # the paths removed
    assert _temps(tmp_path) == sorted(p.name for p in (at_grace, at_stale))
