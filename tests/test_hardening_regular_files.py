"""No reader blocks on a FIFO or reads a device forever (issue 26, item 4): every file the package and the baselines
read back is opened through :func:`bimanual_bench.jsonread.open_regular_file` and refused, naming the file, when it
is not a regular file.

Each read runs in a subprocess with a generous timeout and a memory limit: they only keep the code before the fix
(which blocked forever on a FIFO, or read ``/dev/zero`` into memory without end) from hanging the suite or filling
the machine; the assertion is on the message printed. The size bound is tested at its boundary, in this process.
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from bimanual_bench.jsonread import read_json_file, read_regular_file

CASES = {
    # name: (file name to replace, code run with `path` bound to it, expected "<Error> <path>: <message>")
    "weights": (
        "ckpt/weights.pt",
        "from baselines.graph_network import load_checkpoint\nload_checkpoint(path.parent)",
        "CheckpointError {path}: not a regular file; a weights.pt is a regular file",
    ),
    "predictions (score)": (
        "p.npz",
        "from bimanual_bench.predictions import load_predictions\nload_predictions(path)",
        "PredictionsError {path}: not a regular file; a predictions .npz is a regular file",
    ),
    "predictions (submit)": (
        "p.npz",
        "from bimanual_bench.predictions import load_arrays\nload_arrays(path, None)",
        "SubmissionError {path}: not a regular file; a predictions .npz is a regular file",
    ),
    "cache": (
        "c.npz",
        "from bimanual_bench import cache\ncache.read(path)",
        "CacheError {path}: not a regular file; a cache is a regular file",
    ),
    "run.json": (
        "run/run.json",
        "from baselines.reproduce import _check_run\n_check_run(path.parent, {})",
        "ReproduceError {path}: not a regular file; a run record is a regular file",
    ),
    "metadata.csv": (
        "rec/metadata.csv",
        "from bimanual_bench.kit import read_metadata\nread_metadata(path)",
        "KitFormatError {path}: not a regular file; a metadata.csv is a regular file",
    ),
    "download state": (
        "root/bimacs_download.json",
        "from bimanual_bench.kit.download import read_state\nprint('state', read_state(path.parent))",
        "state {{'version': 1, 'archives': {{}}}}",
    ),
}


def _prepare(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if name == "ckpt/weights.pt":  # a checkpoint folder whose weights file is replaced
        import json

        (path.parent / "checkpoint.json").write_text(json.dumps({"format": "x"}))
    return path


MEMORY_LIMIT = 1536 * 1024 * 1024
"""Heap of a reader process (importing torch needs far less); reading /dev/zero into memory stops there."""


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_DATA, (MEMORY_LIMIT, MEMORY_LIMIT))


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero"])
@pytest.mark.parametrize("case", list(CASES))
def test_a_fifo_or_device_is_refused_without_blocking(case, kind, tmp_path):
    name, code, expected = CASES[case]
    path = _prepare(tmp_path, name)
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to("/dev/zero")
    if case == "weights":  # the checkpoint.json is read first: give it one whose weights hash is checked
        code = (
            "import json\nfrom baselines.graph_network import checkpoint as c\n"
            "c.read_meta = lambda d: {'weights_sha256': 'x', 'config': {}}\n"
            "c.check_meta = lambda *a, **k: None\n" + code
        )
    program = (
        "import sys\nfrom pathlib import Path\npath = Path(sys.argv[1])\ntry:\n"
        + "".join(f"    {line}\n" for line in code.splitlines())
        + "except Exception as exc:\n    print(type(exc).__name__, exc)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    try:
        done = subprocess.run(
            [sys.executable, "-c", program, str(path)],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
            preexec_fn=_limit_memory,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading a {kind} as the {case} file blocked")
    assert done.stdout.strip().splitlines()[-1] == expected.format(path=path), done.stderr[-2000:]


def test_a_file_of_exactly_the_bound_is_read_one_byte_more_is_refused(tmp_path):
    doc = b'{"a": "' + b"x" * 91 + b'"}'
    assert len(doc) == 100
    path = tmp_path / "r.json"
    path.write_bytes(doc)
    assert read_regular_file(path, what="record", max_bytes=100) == doc
    assert read_json_file(path, what="record", max_bytes=100) == {"a": "x" * 91}
    for read in (read_regular_file, read_json_file):
        with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: larger than the 0.00 MB a record may hold$"):
            read(path, what="record", max_bytes=99)


class _RecordError(Exception):
    """A caller's own error kind: the readers raise it, not ``ValueError``."""


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="counts open files through /proc")
def test_a_fifo_is_refused_in_process_and_its_descriptor_closed(tmp_path):
    # In this process (the subprocess checks above are invisible to mutation testing's test selection): opening a
    # FIFO without blocking succeeds, so the refusal must close the descriptor it opened.
    path = tmp_path / "r.json"
    os.mkfifo(path)
    before = _open_fds()
    for _ in range(3):
        with pytest.raises(
            _RecordError, match=f"^{re.escape(str(path))}: not a regular file; a record is a regular file$"
        ):
            read_json_file(path, what="record", max_bytes=100, error=_RecordError)
    assert _open_fds() == before


def test_a_folder_a_link_loop_and_a_missing_file_are_refused_with_the_callers_error(tmp_path):
    for read in (read_regular_file, read_json_file):  # on Linux a folder opens read-only: fstat refuses it
        with pytest.raises(
            _RecordError, match=f"^{re.escape(str(tmp_path))}: not a regular file; a record is a regular file$"
        ):
            read(tmp_path, what="record", max_bytes=100, error=_RecordError)
    loop = tmp_path / "loop.json"
    loop.symlink_to(loop)  # os.open fails with ELOOP: the reason is the system's message, not "a folder"
    with pytest.raises(
        _RecordError, match=f"^{re.escape(str(loop))}: cannot read the record \\(Too many levels of symbolic links\\)$"
    ):
        read_regular_file(loop, what="record", max_bytes=100, error=_RecordError)
    with pytest.raises(_RecordError, match=f"^{re.escape(str(tmp_path / 'none.json'))}: no such record file$"):
        read_regular_file(tmp_path / "none.json", what="record", max_bytes=100, error=_RecordError)
