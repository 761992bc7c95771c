"""``bimanual-bench sim``: clear errors for bad arguments, and nothing half-written."""

from __future__ import annotations

import json

import pytest

from bimanual_bench import kit
from bimanual_bench.cli import main
from bimanual_bench.sim import generate_recording

KEY = "subject_5/task_9_w_sawing/take_3"


def _listing(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def test_generate_writes_a_readable_tree(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["sim", "generate", "--out", str(out), "--keys", KEY, "--quiet", "--processes", "1"]) == 0
    assert "wrote 1 recordings" in capsys.readouterr().out
    assert kit.read_recording(out, KEY).equals(generate_recording("bimacs-sim-v2", KEY))  # the default
    assert kit.cam_norm_path(out).is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["sim"]


def test_unknown_dataset_id(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["sim", "generate", "--out", str(out), "--dataset", "bimacs-sim-v7"]) == 1
    err = capsys.readouterr().err
    assert "unknown simulated dataset 'bimacs-sim-v7'" in err and "bimacs-sim-v1" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert main(["sim", "stats", "--dataset", "nope"]) == 1


def test_unknown_recording_key(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["sim", "generate", "--out", str(out), "--keys", "subject_9/task_1_k_cooking/take_0"]) == 1
    assert "not a recording of bimacs-sim-v2" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_existing_non_empty_output_needs_force(tmp_path, capsys):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    assert main(["sim", "generate", "--out", str(out), "--keys", KEY, "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "not empty" in err and "--force" in err
    assert _listing(out) == ["mine.txt"] and (out / "mine.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]
    # --force replaces it, once the new tree is complete
    assert main(["sim", "generate", "--out", str(out), "--keys", KEY, "--quiet", "--force", "--processes", "1"]) == 0
    assert not (out / "mine.txt").exists() and kit.read_recording(out, KEY).num_frames > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]


def test_an_existing_empty_folder_is_used(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    assert main(["sim", "generate", "--out", str(out), "--keys", KEY, "--quiet", "--processes", "1"]) == 0
    assert kit.list_recordings(out, modality="3d_objects") == [KEY]


def test_unwritable_output(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    out = blocker / "sim"  # its parent is a file: nothing can be created there (even as root)
    assert main(["sim", "generate", "--out", str(out), "--keys", KEY, "--quiet"]) == 1
    assert "cannot" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    deep = blocker / "x" / "y" / "sim"
    assert main(["sim", "generate", "--out", str(deep), "--keys", KEY, "--quiet"]) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    # the output is a file
    assert main(["sim", "generate", "--out", str(blocker), "--keys", KEY, "--quiet"]) == 1
    assert "not a folder" in capsys.readouterr().err


def test_unwritable_output_folder_by_permissions(tmp_path, capsys):
    import os

    if os.geteuid() == 0:
        pytest.skip("permissions do not stop root")
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        assert main(["sim", "generate", "--out", str(parent / "sim"), "--keys", KEY, "--quiet"]) == 1
        assert "cannot" in capsys.readouterr().err
        assert list(parent.iterdir()) == []
    finally:
        parent.chmod(0o700)


def test_a_failure_midway_leaves_nothing_behind(tmp_path, monkeypatch):
    import bimanual_bench.sim.writer as writer

    calls = []

    def failing(root, rec):
        calls.append(rec.key)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(root, rec)

    real = writer.write_recording
    monkeypatch.setattr(writer, "write_recording", failing)
    out = tmp_path / "new" / "sim"
    keys = [KEY, "subject_5/task_9_w_sawing/take_4"]
    assert main(["sim", "generate", "--out", str(out), "--keys", *keys, "--quiet", "--processes", "1"]) == 1
    assert len(calls) == 2
    assert list(tmp_path.iterdir()) == []  # neither the output, the partial folder nor the created parent


def test_stats_json_reports_realism(capsys):
    assert main(["sim", "stats", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["dataset"] == "bimacs-sim-v2" and report["recordings"] == 540 and report["realistic"]
    row = {r["action"]: r for r in report["overall"]}["stir"]
    assert row["real_median"] == 300.0 and row["share_ok"] and row["median_ok"]
    assert set(report["tasks"]) == set(report["action_sets"]) and len(report["tasks"]) == 9


def test_stats_table(capsys):
    assert main(["sim", "stats", "--dataset", "bimacs-sim-mini-v1"]) == 0
    out = capsys.readouterr().out
    assert "real %" in out and "sim median" in out and "task_9_w_sawing" in out and "task_2" not in out


def test_list(capsys):
    assert main(["sim", "list"]) == 0
    out = capsys.readouterr().out
    assert "bimacs-sim-v1" in out and "bimacs-sim-mini-v1" in out and "540" in out
