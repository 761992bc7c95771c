"""Hardening round two (issue 26) for the baselines' commands: ``reproduce --out`` never overwrites files that are not
a run's (item 2) and refuses an ``--out`` that is a file (item 13). Each through the API and the command line:
exit code 1, one line naming the folder, the user's files untouched."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest

from baselines.cli import main
from baselines.reproduce import ReproduceError, reproduce

FAST = {"latent_size": 8, "max_iterations": 3, "eval_every": 3, "val_samples": 64, "predict_batch": 512}


def _files(root: Path) -> dict[str, str]:
    files = (p for p in root.rglob("*") if p.is_file())
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture
def users_folder(tmp_path) -> Path:
    """A folder of the user's own files named like those reproduce writes."""
    out = tmp_path / "mine"
    (out / "figures").mkdir(parents=True)
    (out / "table_i.md").write_text("my notes\n")
    (out / "figures" / "timeline.png").write_bytes(b"my picture")
    return out


def test_reproduce_refuses_a_folder_that_is_not_a_run_folder(users_folder, tiny):
    before = _files(users_folder)
    with pytest.raises(ReproduceError, match=r"mine: not empty and holds no run.json.*new or empty --out"):
        reproduce(tiny, out=users_folder, models=("no-temporal",), folds="1", overrides=FAST, progress=False,
                  log=lambda s: None, device="cpu")  # fmt: skip
    assert _files(users_folder) == before


def test_reproduce_command_refuses_a_folder_of_other_files_and_a_file(users_folder, sim_mini, capsys):
    before = _files(users_folder)
    args = ["reproduce", "--dataset", "bimacs-sim-mini-v1", "--folds", "1", "--models", "no-temporal", "--no-progress"]
    assert main([*args, "--out", str(users_folder)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and f"{users_folder}: not empty" in err
    assert _files(users_folder) == before
    a_file = users_folder / "table_i.md"
    assert main([*args, "--out", str(a_file)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{a_file}: exists and is not a folder" in err
    assert _files(users_folder) == before


def _reproduce(dataset, out):
    return reproduce(dataset, out=out, models=("no-temporal",), folds="1", overrides=FAST, progress=False,
                     log=lambda s: None, device="cpu")  # fmt: skip


BAD_RECORDS = {
    "a list": (b"[1]", "not a reproduce run folder"),
    "a string": (b'"x"', "not a reproduce run folder"),
    "not UTF-8": (b'{"format": "\xff"}', "not UTF-8 text (byte 12)"),
    "nested": (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
}


@pytest.mark.parametrize("case", list(BAD_RECORDS))
def test_resume_with_a_malformed_run_json_is_one_clear_error(case, tiny, tmp_path):
    """Issue 26, item 12: these gave an AttributeError, UnicodeDecodeError or RecursionError traceback."""
    out = tmp_path / "run"
    out.mkdir()
    data, message = BAD_RECORDS[case]
    (out / "run.json").write_bytes(data)
    with pytest.raises(ReproduceError, match=rf"run.json: .*{re.escape(message)}"):
        _reproduce(tiny, out)
    assert sorted(p.name for p in out.iterdir()) == ["run.json"]


@pytest.mark.parametrize("case", list(BAD_RECORDS))
def test_resume_with_a_malformed_result_json_is_one_clear_error(case, tiny, tmp_path):
    out = tmp_path / "run"
    _reproduce(tiny, out)
    result = out / "models" / "no-temporal" / "fold_1" / "result.json"
    data, message = BAD_RECORDS[case]
    result.write_bytes(data)
    message = "expected an object" if case in ("a list", "a string") else message
    with pytest.raises(ReproduceError, match=rf"result.json: .*{re.escape(message)}"):
        _reproduce(tiny, out)
    assert result.read_bytes() == data


@pytest.mark.parametrize("where", ["folder", "under a file"])
def test_predict_out_that_cannot_be_written_is_refused_before_predicting(where, tmp_path, capsys):
    """Issue 26, item 13: ``predict --out`` an existing folder failed with a traceback after predicting."""
    (tmp_path / "a-file").write_text("x")
    out = tmp_path / "folder" if where == "folder" else tmp_path / "a-file" / "p.npz"
    if where == "folder":
        out.mkdir()
    argv = ["predict", "--dataset", "bimacs-sim-mini-v1", "--checkpoint", str(tmp_path / "no-checkpoint")]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    expected = "a folder; expected the path of the file to write" if where == "folder" else "a-file is not a folder"
    assert err.count("\n") == 1 and "Traceback" not in err and f"--out {out}: " in err and expected in err
    assert (tmp_path / "a-file").read_text() == "x"


def test_an_oversized_result_json_is_refused_without_reading_it_whole(tiny, tmp_path):
    """Issue 26, item 5: an 800 MB result.json was read whole (1.88 GB) before it was refused."""
    out = tmp_path / "run"
    _reproduce(tiny, out)
    result = out / "models" / "no-temporal" / "fold_1" / "result.json"
    with open(result, "r+b") as fh:
        fh.truncate(64 * 1024 * 1024 + 1)  # baselines.reproduce.MAX_RESULT_BYTES + 1; sparse: no disk used
    with pytest.raises(ReproduceError, match=r"result.json: larger than the 67.11 MB a pair result may hold"):
        _reproduce(tiny, out)
