"""``metadata.csv`` values no recording has (issue 26, items 4 and 11): a field over the csv module's limit, a
``frameCount`` of 300 000 000 (``kit inspect --skip-bad-frames`` allocated without end) or of 30 digits. Each is one
anomaly naming the file and field, through ``read_metadata`` and ``kit inspect`` (exit 1, one line)."""

from __future__ import annotations

import pytest
from test_kit_cli import KEY_A, small_recording

from bimanual_bench.cli import main
from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit import default_metadata, read_metadata, write_recording
from bimanual_bench.kit.paths import metadata_path

CASES = {
    "long field": ("frameCount,unsigned int,4\ncomment,string," + "x" * 200_000 + "\n", "not a readable CSV file"),
    "huge frame count": ("frameCount,unsigned int,300000000\n", "frameCount 300000000 is larger than 10000000"),
    "30 digits": ("frameCount,unsigned int," + "9" * 30 + "\n", "frameCount 99999999999999999999… is larger than"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_metadata_beyond_any_recording_is_one_anomaly(case, tmp_path, capsys):
    write_recording(tmp_path, small_recording(KEY_A, (2, 3, 3, 1), metadata=default_metadata(4, 30)))
    path = metadata_path(tmp_path, KEY_A)
    body, message = CASES[case]
    header = path.read_text().splitlines()[0]
    path.write_text(f"{header}\nfps,unsigned int,30\n{body}")
    with pytest.raises(KitFormatError, match=message):
        read_metadata(path)
    code = main(["kit", "inspect", "--root", str(tmp_path), "--skip-bad-frames"])
    out, err = capsys.readouterr()
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err and message in err, (out, err)


def test_big_integers_in_frame_files_are_skipped_frames(tmp_path, capsys):
    """Issue 26, item 10: a 401-digit box coordinate (OverflowError) or a 5001-digit integer (ValueError) in one
    frame aborted inspect and prepare for the whole tree even with --skip-bad-frames."""
    import numpy as np

    from bimanual_bench.kit import derived_frame_path

    labels = np.array([[0, 0, 5, 5], [-1, 1, 1, 1]], dtype=np.int16)
    write_recording(
        tmp_path, small_recording(KEY_A, (2, 3, 3, 1), fps=15.0, labels=labels, metadata=default_metadata(4, 15))
    )
    one = derived_frame_path(tmp_path, KEY_A, "3d_objects", 1)
    one.write_text(one.read_text().replace('"x0": 12.0', '"x0": 1' + "0" * 400, 1))
    two = derived_frame_path(tmp_path, KEY_A, "3d_objects", 2)
    two.write_text(two.read_text().replace('"class_index": 0', '"class_index": 1' + "0" * 5000, 1))
    assert main(["kit", "inspect", "--root", str(tmp_path), KEY_A]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "frame 1" in err and "expected a number" in err
    assert main(["kit", "inspect", "--root", str(tmp_path), "--skip-bad-frames"]) == 0
    out = capsys.readouterr().out
    assert f"{KEY_A}: skipped 2 frames: 1 malformed JSON, 1 wrong type" in out, out


def test_an_oversized_metadata_csv_is_refused(tmp_path):
    """Issue 26, item 5: a 300 MB metadata.csv was read whole (1.96 GB)."""
    path = tmp_path / "metadata.csv"
    path.write_text("name,type,value\n")
    with open(path, "r+b") as fh:
        fh.truncate(1024 * 1024 + 1)  # bimanual_bench.kit.metadata.MAX_METADATA_BYTES + 1
    with pytest.raises(KitFormatError, match=r"larger than the 1.05 MB a metadata.csv may hold"):
        read_metadata(path)


def test_a_5001_digit_integer_in_ground_truth_leaves_out_that_recording_only(tmp_path):
    """Issue 26, item 10: json.loads's ValueError aborted preparing the whole tree."""
    import re

    import numpy as np
    from test_kit_cli import KEY_B

    from bimanual_bench.kit import read_dataset
    from bimanual_bench.kit.paths import ground_truth_path

    labels = np.array([[0, 0, 5, 5], [-1, 1, 1, 1]], dtype=np.int16)
    write_recording(
        tmp_path, small_recording(KEY_A, (2, 3, 3, 1), fps=15.0, labels=labels, metadata=default_metadata(4, 15))
    )
    write_recording(
        tmp_path, small_recording(KEY_B, (2, 2, 2), labels=np.zeros((2, 3), np.int16), metadata=default_metadata(3, 30))
    )
    path = ground_truth_path(tmp_path, KEY_A)
    path.write_text(re.sub(r"\b0\b", "1" + "0" * 5000, path.read_text(), count=1))
    assert [r.key for r in read_dataset(tmp_path, strict=False)] == [KEY_B]
