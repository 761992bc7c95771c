"""The folder half of ``bimanual_bench.atomic``: a folder is built hidden, swapped in under the parent's lock, and
what a kill leaves at any step is put back or removed by the next lock holder (hand-made leftovers of each kind)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from bimanual_bench import atomic


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def _tree(folder, **files):
    folder.mkdir(parents=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


def test_a_temporary_folder_is_new_empty_hidden_and_named_for_its_target(tmp_path, monkeypatch):
    parent = tmp_path / "a" / "b"  # made when missing
    first = atomic.new_temp_folder(parent, "entry")
    assert first.parent == parent and first.is_dir() and list(first.iterdir()) == []
    assert first.name.startswith(".tmp-entry-") and len(first.name) == len(".tmp-entry-") + 8
    assert atomic._leftover_target(first.name) == "entry"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(first.stat().st_mode) == 0o777 & ~umask
    # a name already taken is skipped, not reused or raised
    tokens = iter([first.name[-8:], "0badc0de"])
    monkeypatch.setattr(atomic.secrets, "token_hex", lambda n: next(tokens))
    second = atomic.new_temp_folder(parent, "entry")
    assert second.name == ".tmp-entry-0badc0de" and _names(parent) == sorted([first.name, second.name])


def test_installing_where_nothing_is_renames_the_folder_into_place(tmp_path):
    tmp = atomic.new_temp_folder(tmp_path, "entry")
    (tmp / "scores.json").write_text("{}")
    atomic.install_folder(tmp, tmp_path / "entry")
    assert _names(tmp_path) == ["entry"] and _names(tmp_path / "entry") == ["scores.json"]


@pytest.mark.parametrize("kind", ["folder", "file", "dangling link"])
def test_an_existing_target_is_refused_without_overwrite_and_both_are_kept(tmp_path, kind):
    target = tmp_path / "entry"
    if kind == "folder":
        _tree(target, **{"old.txt": "old"})
    elif kind == "file":
        target.write_text("a file")
    else:
        target.symlink_to(tmp_path / "nowhere")
    tmp = _tree(tmp_path / ".tmp-entry-00000000", **{"new.txt": "new"})
    with pytest.raises(FileExistsError, match=f"{target} exists"):
        atomic.install_folder(tmp, target)
    assert os.path.lexists(target) and _names(tmp) == ["new.txt"]  # nothing moved; tmp is the caller's to remove
    assert _names(tmp_path) == sorted(["entry", tmp.name])


def test_overwrite_swaps_the_new_folder_in_and_removes_the_old_one(tmp_path):
    target = _tree(tmp_path / "entry", **{"old.txt": "old", "shared.txt": "old"})
    tmp = _tree(tmp_path / ".tmp-entry-00000000", **{"new.txt": "new", "shared.txt": "new"})
    atomic.install_folder(tmp, target, overwrite=True)
    assert _names(tmp_path) == ["entry"]  # no .old-* or .tmp-* folder left
    assert _names(target) == ["new.txt", "shared.txt"] and (target / "shared.txt").read_text() == "new"


def test_leftover_folder_names_map_to_their_target(tmp_path):
    cases = {
        ".tmp-entry-1a2b3c4d": "entry",
        ".old-entry-1a2b3c4d": "entry",
        ".tmp-my-entry-1a2b3c4d": "my-entry",  # the last dash splits off the random part
        ".old-a-b-c": "a-b",
        ".tmp-noseparator": None,  # no random part
        ".tmp--1a2b3c4d": None,  # an empty target name
        ".tmp-": None,
        ".lock": None,
        "tmp-entry-1a2b3c4d": None,  # not hidden: a user's folder
        "entry": None,
    }
    for name, target in cases.items():
        assert atomic._leftover_target(name) == target, name


def test_leftovers_lists_interrupted_folders_and_named_writes_only(tmp_path):
    for name in ("entry", ".tmp-entry-00000001", ".old-other-00000002", "notes", ".tmp-noseparator"):
        (tmp_path / name).mkdir()
    (tmp_path / ".lock").write_text("")
    write = tmp_path / ".README.md.host.123.abcd.tmp"  # an atomic write of README.md
    write.write_text("half")
    (tmp_path / ".README.md.notmine").write_text("")  # same prefix, not this module's form
    (tmp_path / ".index.html.host.123.abcd.tmp").write_text("")  # a write of a file not asked about
    assert atomic.leftovers(tmp_path) == [tmp_path / ".old-other-00000002", tmp_path / ".tmp-entry-00000001"]
    assert atomic.leftovers(tmp_path, temp_files_of=("README.md",)) == [
        tmp_path / ".old-other-00000002",
        tmp_path / ".tmp-entry-00000001",
        write,
    ]
    assert atomic.leftovers(tmp_path / "missing") == []  # nothing there: nothing to undo


def test_recovery_puts_back_an_old_folder_whose_target_a_kill_left_missing(tmp_path):
    """Killed between the two renames of an overwrite: the old folder is aside, the new one still hidden."""
    _tree(tmp_path / ".old-entry-00000001", **{"old.txt": "old"})
    _tree(tmp_path / ".tmp-entry-00000002", **{"new.txt": "new"})
    actions = atomic.recover_folders(tmp_path)
    assert _names(tmp_path) == ["entry"] and (tmp_path / "entry" / "old.txt").read_text() == "old"
    assert actions == [
        f"{tmp_path / 'entry'}: put back from .old-entry-00000001, left by an interrupted replace",
        f"{tmp_path / '.tmp-entry-00000002'}: removed, left by an interrupted write",
    ]


def test_recovery_removes_an_old_folder_once_the_new_one_is_in_place(tmp_path):
    """Killed after the new folder went in, before the old one was removed: the new one stays."""
    _tree(tmp_path / "entry", **{"new.txt": "new"})
    _tree(tmp_path / ".old-entry-00000001", **{"old.txt": "old"})
    assert atomic.recover_folders(tmp_path) == [
        f"{tmp_path / '.old-entry-00000001'}: removed, left by an interrupted write"
    ]
    assert _names(tmp_path) == ["entry"] and _names(tmp_path / "entry") == ["new.txt"]


def test_recovery_removes_temporary_files_and_links_without_following_them(tmp_path):
    keep = _tree(tmp_path / "elsewhere", **{"precious.txt": "keep"})
    (tmp_path / ".tmp-entry-00000001").symlink_to(keep, target_is_directory=True)  # a link, never its target
    write = tmp_path / ".README.md.host.123.abcd.tmp"
    write.write_text("half")
    (tmp_path / ".old-gone-00000002").write_text("a file where a folder was expected")
    actions = atomic.recover_folders(tmp_path, temp_files_of=("README.md",))
    assert _names(tmp_path) == ["elsewhere", "gone"]  # the .old-* file went back under its target's name
    assert _names(keep) == ["precious.txt"]
    assert actions == [
        f"{tmp_path / 'gone'}: put back from .old-gone-00000002, left by an interrupted replace",
        f"{tmp_path / '.tmp-entry-00000001'}: removed, left by an interrupted write",
        f"{write}: removed, left by an interrupted write",
    ]
    assert atomic.recover_folders(tmp_path, temp_files_of=("README.md",)) == []  # nothing left to undo


_TRY_LOCK = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDWR)
try:
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
except BlockingIOError:
    print("held")
else:
    print("free")
"""


@pytest.mark.skipif(os.name == "nt", reason="flock is POSIX")
def test_the_folder_lock_is_exclusive_across_processes_and_released_after_the_block(tmp_path):
    folder = tmp_path / "board"  # made when missing

    def other_process_sees() -> str:
        run = subprocess.run([sys.executable, "-c", _TRY_LOCK, str(folder / atomic.LOCK_NAME)], capture_output=True)
        assert run.returncode == 0, run.stderr.decode()
        return run.stdout.decode().strip()

    with atomic.folder_lock(folder) as lock:
        assert lock == folder / atomic.LOCK_NAME and lock.is_file()
        assert other_process_sees() == "held"
    assert other_process_sees() == "free"
    with pytest.raises(RuntimeError, match="inside"):  # an error in the block releases it too
        with atomic.folder_lock(folder):
            raise RuntimeError("inside")
    assert other_process_sees() == "free"
