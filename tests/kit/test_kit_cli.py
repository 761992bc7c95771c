"""``bimanual-bench kit inspect`` on small trees written by the tests."""

from __future__ import annotations

import os

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.cli import main
from bimanual_bench.kit import default_metadata, derived_frame_path, write_recording
from bimanual_bench.recording import Recording

KEY_A = "subject_1/task_9_w_sawing/take_0"
KEY_B = "subject_2/task_1_k_cooking/take_4"


def small_recording(key, counts, *, fps=30.0, labels=None, metadata=None):
    counts = np.asarray(counts)
    m = int(counts.sum())
    rows = [k for n in counts for k in range(n)]
    classes = (vocab.LEFT_HAND, vocab.RIGHT_HAND, vocab.OBJECT_ID["bowl"])
    return Recording(
        key=key,
        fps=fps,
        frame_offsets=np.concatenate(([0], np.cumsum(counts))),
        class_ids=np.array([classes[k] for k in rows], dtype=np.int8),
        instance_ids=np.array(rows, dtype=np.int32),
        instance_names=("LeftHand_0", "RightHand_1", "bowl_2")[: max(counts)],
        boxes=np.arange(m * 6, dtype=np.float64).reshape(m, 6),
        past_boxes=np.arange(m * 6, dtype=np.float64).reshape(m, 6) - 1,
        certainties=np.ones(m),
        detector_class=np.array([vocab.DETECTOR_CLASS_INDEX[classes[k]] for k in rows], dtype=np.int16),
        colours=np.zeros((m, 3), dtype=np.uint8),
        relations=np.zeros(int((counts**2).sum()), dtype=np.uint16),
        labels=labels,
        metadata=metadata or {},
    )


@pytest.fixture
def tree(tmp_path):
    labels = np.array([[0, 0, 5, 5], [-1, 1, 1, 1]], dtype=np.int16)
    write_recording(
        tmp_path, small_recording(KEY_A, (2, 3, 3, 1), fps=15.0, labels=labels, metadata=default_metadata(4, 15))
    )
    write_recording(tmp_path, small_recording(KEY_B, (2, 2, 2), metadata=default_metadata(3, 30)))
    return tmp_path


def table_rows(out):
    return [line.split() for line in out.splitlines()[2:] if line.startswith("subject_")]


def test_inspect_all(tree, capsys):
    assert main(["kit", "inspect", "--root", str(tree)]) == 0
    out = capsys.readouterr().out
    header = out.splitlines()[0].split()
    assert header == ["key", "fps", "frames", "instances/frame", "labelled", "right", "labelled", "left", "skipped"]
    assert table_rows(out) == [
        [KEY_A, "15", "4", "2.25", "4", "3", "0"],
        [KEY_B, "30", "3", "2.00", "-", "-", "0"],
    ]


def test_inspect_one_key(tree, capsys):
    assert main(["kit", "inspect", "--root", str(tree), KEY_B]) == 0
    assert table_rows(capsys.readouterr().out) == [[KEY_B, "30", "3", "2.00", "-", "-", "0"]]


def test_inspect_error_is_clean(tree, capsys):
    bad = derived_frame_path(tree, KEY_A, "3d_objects", 2)
    bad.write_text('[{"class_name": ')
    assert main(["kit", "inspect", "--root", str(tree)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("bimanual-bench: error: ")
    assert str(bad) in err and "frame 2" in err and "malformed JSON" in err


def test_inspect_skip_bad_frames(tree, capsys):
    derived_frame_path(tree, KEY_A, "3d_objects", 2).write_text("[")
    derived_frame_path(tree, KEY_A, "3d_objects", 3).write_text(
        derived_frame_path(tree, KEY_A, "3d_objects", 3).read_text().replace("LeftHand", "lefthand")
    )
    assert main(["kit", "inspect", "--root", str(tree), "--skip-bad-frames"]) == 0
    out = capsys.readouterr().out
    assert table_rows(out)[0] == [KEY_A, "15", "4", "1.25", "4", "3", "2"]
    assert f"{KEY_A}: skipped 2 frames: 1 malformed JSON, 1 unknown class_name" in out


def test_inspect_fps_fallback(tmp_path, capsys):
    write_recording(tmp_path, small_recording(KEY_B, (1, 1)))
    assert main(["kit", "inspect", "--root", str(tmp_path)]) == 1
    assert "pass fps=" in capsys.readouterr().err
    assert main(["kit", "inspect", "--root", str(tmp_path), "--fps", "15"]) == 0
    assert table_rows(capsys.readouterr().out) == [[KEY_B, "15", "2", "1.00", "-", "-", "0"]]


def test_inspect_empty_root(tmp_path, capsys):
    assert main(["kit", "inspect", "--root", str(tmp_path)]) == 1
    assert "no recordings with 3d_objects" in capsys.readouterr().err
    assert main(["kit", "inspect", "--root", str(tmp_path / "missing")]) == 1
    assert "not a folder" in capsys.readouterr().err


def test_kit_without_subcommand_prints_help(capsys):
    assert main(["kit"]) == 2
    assert "inspect" in capsys.readouterr().out


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/zero"), reason="needs POSIX special files")
@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "loop"])
def test_inspect_refuses_a_frame_that_is_not_a_regular_file(tree, capsys, kind):
    bad = derived_frame_path(tree, KEY_A, "spatial_relations", 1)
    bad.unlink()
    if kind == "fifo":
        os.mkfifo(bad)
    else:
        os.symlink("/dev/zero" if kind == "dev_zero" else bad, bad)
    assert main(["kit", "inspect", "--root", str(tree)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("bimanual-bench: error: ") and "Traceback" not in err
    assert str(bad) in err and "not a regular file" in err
    assert main(["kit", "inspect", "--root", str(tree), "--skip-bad-frames"]) == 0
    assert f"{KEY_A}: skipped 1 frame: 1 not a regular file" in capsys.readouterr().out
