"""Adversarial leaderboard inputs (issue 18): whole-string names and links, bounded metadata, .npz members checked
from their headers before any data is read, no Markdown from a field into the tables, a ``verify`` that reports
every malformed entry file instead of crashing. Each bad input also goes through the public command and must give
exit code 1 and one message naming the file and field, never a traceback."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_leaderboard_submit import META, snapshot

from bimanual_bench.cli import main
from bimanual_bench.leaderboard import (
    MetadataError,
    SubmissionError,
    check_entry_name,
    make_submission,
    read_meta,
    submit,
    validate_meta,
)


@pytest.fixture(scope="module")
def sub(sim_mini, tmp_path_factory):
    """A valid submission of random scores (no evaluation run: the latency is given)."""
    rng = np.random.default_rng(0)
    preds = {k: rng.random((sim_mini[k].num_frames, 2, 14), dtype=np.float32) for k in sim_mini.keys}
    meta = {**META, "latency_ms_median": 1.0, "latency_ms_p95": 2.0}
    return make_submission(preds, meta, tmp_path_factory.mktemp("sub") / "sub.npz", dataset=sim_mini)


@pytest.fixture(scope="module")
def board_template(sub, tmp_path_factory):
    lb = tmp_path_factory.mktemp("board") / "lb"
    submit(sub.predictions, sub.meta, leaderboard=lb, entry="first")
    return lb


@pytest.fixture
def board(board_template, tmp_path):
    """A leaderboard with one valid entry ``first``, copied fresh for every test."""
    lb = tmp_path / "lb"
    shutil.copytree(board_template, lb)
    return lb


def run(argv, capsys) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    assert "Traceback" not in out.err + out.out
    return rc, out.out + out.err


def submit_args(sub, lb, meta=None, predictions=None, *extra):
    return ["submit", predictions or sub.predictions, "--meta", meta or sub.meta, "--leaderboard", lb, *extra]


def write_meta(tmp_path: Path, sub, **changes) -> Path:
    meta = json.loads(sub.meta.read_text())
    meta.update(changes)
    path = tmp_path / "changed.meta.json"
    path.write_text(json.dumps(meta))
    return path


# --- 3. names, links and paths are whole strings: no trailing newline ----------------------------------------------


@pytest.mark.parametrize("name", ["nl\n", "ok-name\n", "a\nb"])
def test_entry_name_with_a_newline_is_refused(name, sub, board, capsys):
    with pytest.raises(SubmissionError, match="entry name"):
        check_entry_name(name)
    before = snapshot(board)
    rc, text = run(submit_args(sub, board, None, None, "--entry", name), capsys)
    assert rc == 1 and "entry name" in text
    assert snapshot(board) == before


@pytest.mark.parametrize(
    "field, value",
    [
        ("code", "https://example.org/code\n"),
        ("code", "baselines/graph_network\n"),
        ("paper", "https://example.org/paper\n"),
        ("content_hash", "0" * 64 + "\n"),
    ],
)
def test_links_paths_and_hashes_with_a_trailing_newline_are_refused(field, value, sub, board, tmp_path, capsys):
    meta = json.loads(sub.meta.read_text())
    with pytest.raises(SubmissionError, match=f"field '{field}'"):
        validate_meta({**meta, field: value})
    before = snapshot(board)
    rc, text = run(submit_args(sub, board, write_meta(tmp_path, sub, **{field: value})), capsys)
    assert rc == 1 and f"field '{field}'" in text and "changed.meta.json" in text
    assert snapshot(board) == before


# --- 6. read_meta: bounded, and JSON that Python cannot hold is a clear error ---------------------------------------


def _meta_text(sub, kind: str) -> str:
    text = sub.meta.read_text()
    if kind == "huge-integer":
        return text.replace('"parameters": 0', '"parameters": 1' + "0" * 5000)
    if kind == "deep-nesting":
        return text.replace('"seeds": []', '"seeds": ' + "[" * 100_000 + "]" * 100_000)
    if kind == "oversized":
        return json.dumps({**json.loads(text), "notes": "x" * 2_000_000})
    if kind == "not-utf8":
        return text.replace("Counting agent", "Counting agent \udcff")
    raise AssertionError(kind)


BAD_META_FILES = {
    "huge-integer": "not a valid meta.json",
    "deep-nesting": "not a valid meta.json (nested too deeply)",
    "oversized": "larger than the 1.05 MB a meta.json may hold",
    "not-utf8": "not UTF-8 text",
}


@pytest.mark.parametrize("kind", sorted(BAD_META_FILES))
def test_unholdable_or_oversized_meta_is_a_clear_error(kind, sub, board, tmp_path, capsys):
    path = tmp_path / "bad.meta.json"
    path.write_bytes(_meta_text(sub, kind).encode("utf-8", "surrogateescape"))
    with pytest.raises(MetadataError, match=f"{path}: {re.escape(BAD_META_FILES[kind])}"):
        read_meta(path)
    before = snapshot(board)
    rc, text = run(submit_args(sub, board, path), capsys)
    assert rc == 1 and str(path) in text and BAD_META_FILES[kind] in text
    assert snapshot(board) == before
