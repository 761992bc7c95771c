"""Adversarial leaderboard inputs (issue 18): whole-string names and links, bounded metadata, .npz members checked
from their headers before any data is read, no Markdown from a field into the tables, a ``verify`` that reports
every malformed entry file instead of crashing. Each bad input also goes through the public command and must give
exit code 1 and one message naming the file and field, never a traceback."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from builders import board_copy
from test_leaderboard_submit import DATASET, META, snapshot

from bimanual_bench.cli import main
from bimanual_bench.leaderboard import (
    MetadataError,
    SubmissionError,
    check_entry_name,
    make_submission,
    read_meta,
    read_predictions,
    submit,
    validate_meta,
    verify,
)
from bimanual_bench.predictions import max_submission_bytes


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
    return board_copy(board_template, tmp_path)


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


# --- 1. .npz members are checked from their headers before any data is read ----------------------------------------


def _npy_header(shape, descr: str) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _zip(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _compact_members(sub) -> dict[str, bytes]:
    """The members of the valid compact submission, as raw .npy bytes."""
    with zipfile.ZipFile(sub.predictions) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def _peak_bytes(fn) -> tuple[int, BaseException | None]:
    """The largest traced allocation total while ``fn`` ran (numpy's data buffers included), and what it raised."""
    tracemalloc.start()
    try:
        fn()
        raised = None
    except BaseException as exc:  # returned to the caller
        raised = exc
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak, raised


def _huge_declared(kind: str, sub, sim_mini, tmp_path: Path) -> tuple[Path, str]:
    """A file of a few hundred bytes whose member's header declares a huge array; and the expected message."""
    if kind == "full-scores":
        key = sim_mini.keys[0]
        n = sim_mini[key].num_frames
        path = _zip(tmp_path / "huge_full.npz", {f"{key}.npy": _npy_header((10**9, 2, 14), "<f4")})
        return path, f"{key}: scores have shape (1000000000, 2, 14), expected ({n}, 2, 14)"
    members = _compact_members(sub)
    members["top3.npy"] = _npy_header((10**9, 2, 3), "|u1")
    path = _zip(tmp_path / "huge_compact.npz", members)
    return path, "array 'top3' declares shape (1000000000, 2, 3)"


@pytest.mark.parametrize("kind", ["full-scores", "compact"])
def test_a_member_declaring_a_huge_array_is_refused_without_allocating(kind, sub, sim_mini, board, tmp_path, capsys):
    path, message = _huge_declared(kind, sub, sim_mini, tmp_path)
    assert path.stat().st_size < 20_000
    t0 = time.perf_counter()
    peak, raised = _peak_bytes(lambda: read_predictions(path, sim_mini))
    assert time.perf_counter() - t0 < 5.0
    assert isinstance(raised, SubmissionError) and message in str(raised) and str(path) in str(raised), raised
    assert peak < 20e6, peak
    before = snapshot(board)
    rc, text = run(submit_args(sub, board, None, path, "--entry", "huge"), capsys)
    assert rc == 1 and message in text and str(path) in text
    assert snapshot(board) == before


def test_a_highly_compressible_member_is_refused_before_it_is_inflated(sub, sim_mini, tmp_path):
    key = sim_mini.keys[0]
    path = tmp_path / "zeros.npz"
    np.savez_compressed(path, **{key: np.zeros((300_000, 2, 14), np.float32)})  # 34 MB of zeros in ~40 KB
    assert path.stat().st_size < 1e6
    peak, raised = _peak_bytes(lambda: read_predictions(path, sim_mini))
    assert isinstance(raised, SubmissionError) and f"{key}: scores have shape (300000, 2, 14)" in str(raised), raised
    assert peak < 5e6, peak


def test_a_file_larger_than_any_submission_is_refused_unopened(sub, sim_mini, tmp_path):
    path = tmp_path / "big.npz"
    path.write_bytes(b"PK\x03\x04" + bytes(max_submission_bytes(sim_mini)))
    with pytest.raises(SubmissionError, match="larger than any predictions file of bimacs-sim-mini-v1"):
        read_predictions(path, sim_mini)


def test_verify_refuses_a_stored_member_declaring_a_huge_array(sub, sim_mini, board, tmp_path, capsys):
    stored = board / DATASET / "first" / "predictions.npz"
    members = _compact_members(sub)
    members["frame.npy"] = _npy_header((10**9,), "<u4")
    _zip(stored, members)
    peak, raised = _peak_bytes(lambda: verify(board))
    assert raised is None and peak < 50e6, (peak, raised)
    rc, text = run(["leaderboard", "verify", "--leaderboard", board], capsys)
    assert rc == 1 and f"{stored}: array 'frame' declares shape (1000000000,)" in text


# --- 4. no field reaches the rendered tables as Markdown; verify checks folder names like submit ------------------

EVIL = {
    "method": "Evil](https://evil.example/a) ![x](https://evil.example/x.png) <img src=https://evil.example/y.png>",
    "description": "Line one\n\n# A heading | with a cell\n<script>alert(1)</script> `code` *bold*",
    "hardware": "CPU | GPU ![h](https://evil.example/h.png)",
    "preset": "quick](https://evil.example/p)",
    "paper": "https://example.org/p)![i](https://evil.example/i.png)",
    "code": "https://example.org/c)<b>[x](y)",
}
_UNESCAPED = re.compile(r"(?<!\\)[\[\]<>!`*]")
_LINK = re.compile(r"\[((?:\\.|[^\\\[\]])*)\]\(([^()\s<>\[\]]*)\)")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]


def test_no_field_reaches_the_tables_as_markdown(sub, tmp_path, capsys):
    from bimanual_bench.leaderboard.figures import FIGURES, FIGURES_DIR
    from bimanual_bench.leaderboard.render import HEADERS

    lb = tmp_path / "lb"
    rc, text = run(submit_args(sub, lb, write_meta(tmp_path, sub, **EVIL), None, "--entry", "evil"), capsys)
    assert rc == 0, text
    table = (lb / DATASET / "README.md").read_text()
    index = (lb / "README.md").read_text()
    # no image anywhere but the figures render made (under _figures/)
    images = [line for line in (table + index).splitlines() if "![" in line]
    assert images == [f"![{caption}]({FIGURES_DIR}/{name})" for name, caption in FIGURES.items()]
    rows = [line for line in (table + index).splitlines() if "evil" in line or "Evil" in line]
    assert len(rows) == 3, rows  # the ranked table, the per-fold table, the index: one line each
    ranked, fold_row, index_row = rows
    assert len(_cells(ranked)) == len(HEADERS)
    assert len(_cells(fold_row)) == 5 and len(_cells(index_row)) == 5
    for row in rows:
        links = _LINK.findall(row)
        rest = _LINK.sub("LINK", row)
        assert not _UNESCAPED.search(rest), (row, rest)
        for label, _ in links:
            assert re.fullmatch(r"`[a-z0-9-]+`", label) or not _UNESCAPED.search(label), label  # a dataset id
    cells = dict(zip(HEADERS, _cells(ranked)))
    assert _LINK.fullmatch(cells["entry"]).groups() == ("evil", "evil/")
    assert _LINK.fullmatch(cells["method"])[2] == "https://example.org/c%29%3Cb%3E%5Bx%5D%28y%29"
    assert _LINK.fullmatch(cells["paper"]).groups() == (
        "paper",
        "https://example.org/p%29!%5Bi%5D%28https://evil.example/i.png%29",
    )
    assert cells["hardware"].startswith("CPU \\| GPU \\!\\[h\\]")
    assert "Line one # A heading \\| with a cell \\<script\\>" in fold_row
    assert verify(lb).ok


@pytest.mark.parametrize("name", ["Odd Name|x", "nl\n", "UPPER"])
def test_verify_checks_folder_names_with_the_submit_rule(name, board, capsys):
    shutil.copytree(board / DATASET / "first", board / DATASET / name)
    rc, text = run(["leaderboard", "verify", "--leaderboard", board], capsys)
    assert rc == 1 and f"{board / DATASET / name}: entry name {name!r} is not valid" in text


# --- 5. verify reports every malformed entry file by entry and field, and goes on -----------------------------------


def _edit_json(path: Path, change) -> None:
    doc = json.loads(path.read_text())
    doc = change(doc)
    path.write_text(json.dumps(doc))


def _set(key, value):
    def change(doc):
        doc[key] = value
        return doc

    return change


def _drop(key):
    def change(doc):
        del doc[key]
        return doc

    return change


MALFORMED = {
    # entry: (file, change, expected fragments after "<entry folder>/<file>: ")
    "score-string": (
        "scores.json",
        _set("top1_macro_f1", "high"),
        ["field 'top1_macro_f1' must be a number, got 'high'"],
    ),
    "score-missing": ("scores.json", _drop("f1@50"), ["field 'f1@50' missing"]),
    "scores-list": ("scores.json", lambda d: [d], ["must be a JSON object, got list"]),
    "meta-no-method": ("meta.json", _drop("method"), ["missing metadata field(s) ['method']"]),
    "meta-list": ("meta.json", lambda d: [d], ["metadata must be a JSON object, got list"]),
    "meta-fields": (
        "meta.json",
        lambda d: {**d, "inputs": [], "parameters": "many", "seeds": "1"},
        [
            "field 'inputs' must be an object with true/false",
            "field 'parameters' must be a non-negative integer, got 'many'",
            "field 'seeds' must be a list of integer seeds",
        ],
    ),
}


@pytest.fixture
def malformed_board(board):
    """``first`` intact, and one copy of it per kind of malformed file."""
    for name, (fname, change, _) in MALFORMED.items():
        e_dir = board / DATASET / name
        shutil.copytree(board / DATASET / "first", e_dir)
        _edit_json(e_dir / fname, change)
    return board


def test_verify_reports_every_malformed_entry_file_and_goes_on(malformed_board, capsys):
    board = malformed_board
    rc, text = run(["leaderboard", "verify", "--leaderboard", board], capsys)
    assert rc == 1
    for name, (fname, _, fragments) in MALFORMED.items():
        for fragment in fragments:
            assert f"{board / DATASET / name / fname}: {fragment}" in text, (name, fragment, text)
    report = verify(board)
    assert len(report.entries) == len(MALFORMED) + 1
    assert not any("/first" in p for p in report.problems), report.problems  # the sound entry re-scores cleanly
    # render refuses the board the same way, naming every problem, with no traceback
    rc, text = run(["leaderboard", "render", "--leaderboard", board], capsys)
    assert rc == 1
    for name, (fname, _, fragments) in MALFORMED.items():
        assert f"{board / DATASET / name / fname}: {fragments[0]}" in text


def test_verify_names_unreadable_and_oversized_entry_files(board, capsys):
    entry = board / DATASET / "first"
    (entry / "scores.json").write_text('{"top1_macro_f1": ' + "[" * 100_000 + "]" * 100_000 + "}")
    (entry / "meta.json").write_bytes(b"\xff\xfe not utf-8")
    with open(entry / "predictions.npz", "r+b") as fh:
        fh.truncate(6_000_000)  # over the 5 MB an entry may hold
    rc, text = run(["leaderboard", "verify", "--leaderboard", board], capsys)
    assert rc == 1
    assert f"{entry / 'scores.json'}: not a valid scores.json (nested too deeply)" in text
    assert f"{entry / 'meta.json'}: not UTF-8 text" in text
    assert f"{entry / 'predictions.npz'}: larger than the 5.24 MB an entry may hold" in text


def test_a_zero_dimensional_frame_array_is_a_clear_error(sub, sim_mini, board, tmp_path, capsys):
    with np.load(sub.predictions) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["frame"] = np.array(3, np.uint32)
    path = tmp_path / "scalar_frame.npz"
    np.savez_compressed(path, **arrays)
    rc, text = run(submit_args(sub, board, None, path, "--entry", "scalar"), capsys)
    assert rc == 1 and f"{path}: 'recording' (" in text and "and 'frame' () must be equal 1-D" in text


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_record_that_is_not_a_regular_file_is_refused_without_reading_it(kind, tmp_path):
    """``meta.json`` (and every record read back: scores, checkpoints, runs) must be a regular file: a FIFO there
    blocked the reader forever (this runs in a subprocess with a timeout, so the old behaviour fails, not hangs)."""
    import subprocess
    import sys

    path = tmp_path / "meta.json"
    os.mkfifo(path) if kind == "fifo" else path.mkdir()
    code = (
        "import sys\nfrom bimanual_bench.leaderboard.meta import read_meta\n"
        "try:\n    read_meta(sys.argv[1])\nexcept Exception as exc:\n    print(type(exc).__name__, exc)\n"
    )
    try:
        done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading a {kind} as meta.json blocked")
    assert done.stdout.strip() == f"MetadataError {path}: not a regular file; a meta.json is a regular file"
