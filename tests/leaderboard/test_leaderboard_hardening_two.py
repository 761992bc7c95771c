"""Leaderboard hardening, round two (issue 26). Submissions never lost (items 1 and 3): concurrent ``submit``s of one
entry in real processes, and a kill injected at every step of ``submit --overwrite`` and ``render``, each followed
by what the next command sees. ``verify`` fails on a missing path and on an entry folder holding anything but its
three files (item 7).

The processes are forked (Linux); the race is made certain, not timed: every submitter waits at a barrier once it
has validated and scored, so all of them pass the early "exists" check before any writes.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from test_leaderboard_submit import META, snapshot

from bimanual_bench.cli import main
from bimanual_bench.leaderboard import entries as entries_module
from bimanual_bench.leaderboard import make_submission, render_leaderboard, submit, verify

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="forks processes")

N = 6
KILLED = 17  # exit code of a process killed by the injection
LOCK_NAME = ".lock"  # bimanual_bench.atomic.LOCK_NAME, the lock file submit and render take


@pytest.fixture(scope="module")
def preds(sim_mini, tmp_path_factory):
    """One compact predictions file and ``N`` metadata files that differ only in the description."""
    rng = np.random.default_rng(0)
    scores = {k: rng.random((sim_mini[k].num_frames, 2, 14), dtype=np.float32) for k in sim_mini.keys}
    folder = tmp_path_factory.mktemp("race")
    sub = make_submission(scores, {**META, "latency_ms_median": 1.0, "latency_ms_p95": 2.0}, folder / "p.npz",
                          dataset=sim_mini)  # fmt: skip
    meta = json.loads(sub.meta.read_text())
    metas = []
    for i in range(N):
        path = folder / f"meta{i}.json"
        path.write_text(json.dumps({**meta, "description": f"Random scores, writer {i}."}))
        metas.append(path)
    return sub.predictions, metas


def _submitter(i, barrier, predictions, meta, lb, overwrite, err):
    """A child process: ``bimanual-bench submit`` of entry ``race``, waiting at ``barrier`` once it has scored."""
    sys.stderr = open(err, "w")  # noqa: SIM115 - the process ends with os._exit
    original = entries_module.prepare_entry

    def scored_then_wait(*args, **kwargs):
        out = original(*args, **kwargs)
        barrier.wait(timeout=300)
        return out

    entries_module.prepare_entry = scored_then_wait
    argv = ["submit", str(predictions), "--meta", str(meta), "--leaderboard", str(lb), "--entry", "race"]
    rc = main([*argv, "--overwrite"] if overwrite else argv)
    sys.stderr.flush()
    os._exit(rc)


def _race(preds, lb: Path, tmp_path: Path, *, overwrite: bool) -> tuple[list[int], list[str]]:
    predictions, metas = preds
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(N)
    errs = [tmp_path / f"err{i}.txt" for i in range(N)]
    procs = [
        ctx.Process(target=_submitter, args=(i, barrier, predictions, metas[i], lb, overwrite, errs[i]))
        for i in range(N)
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=600)
    return [p.exitcode for p in procs], [e.read_text() for e in errs]


def _hidden(lb: Path) -> list[str]:
    """Every hidden name in the leaderboard and its dataset folders, but the lock file."""
    return sorted(str(p.relative_to(lb)) for p in lb.rglob(".*") if p.name != LOCK_NAME)


def _writer(lb: Path) -> str:
    return json.loads((lb / "bimacs-sim-mini-v1" / "race" / "meta.json").read_text())["description"]


def test_of_concurrent_submits_of_one_entry_exactly_one_is_added(preds, tmp_path):
    lb = tmp_path / "lb"
    codes, errs = _race(preds, lb, tmp_path, overwrite=False)
    assert sorted(codes) == [0] + [1] * (N - 1), (codes, errs)
    winner = codes.index(0)
    assert _writer(lb) == f"Random scores, writer {winner}."
    for code, err in zip(codes, errs):
        if code:
            assert err.count("\n") == 1 and "Traceback" not in err
            assert "entry" in err and "race exists; pass --overwrite" in err
    assert _hidden(lb) == []
    assert verify(lb).ok


def test_concurrent_overwrites_leave_one_whole_entry_and_no_leftovers(preds, tmp_path):
    lb = tmp_path / "lb"
    codes, errs = _race(preds, lb, tmp_path, overwrite=True)
    assert codes == [0] * N, (codes, errs)
    assert _writer(lb) in {f"Random scores, writer {i}." for i in range(N)}
    assert sorted(p.name for p in (lb / "bimacs-sim-mini-v1" / "race").iterdir()) == sorted(entries_module.ENTRY_FILES)
    assert _hidden(lb) == []
    report = verify(lb)
    assert report.ok, report.text()


# --- a kill at every step ------------------------------------------------------------------------------------------

STEPS = (("os", "mkdir"), ("os", "rename"), ("os", "replace"), ("os", "fsync"), ("shutil", "rmtree"))
"""The calls a kill is injected before: every change to the file system ``submit`` and ``render`` make."""


def _killed_at(step: int, action, err: Path) -> int:
    """Run ``action()`` in a child process killed (``os._exit``) just before its ``step``-th file-system call
    (counted from the moment the submission has been scored); its exit code."""

    def child():
        sys.stderr = open(err, "w")  # noqa: SIM115 - the process ends with os._exit
        count = [0]
        live = [False]
        modules = {"os": os, "shutil": shutil}
        for mod, name in STEPS:
            real = getattr(modules[mod], name)

            def counted(*args, _real=real, **kwargs):
                if live[0]:
                    count[0] += 1
                    if count[0] == step:
                        os._exit(KILLED)
                return _real(*args, **kwargs)

            setattr(modules[mod], name, counted)
        original = entries_module.prepare_entry

        def scored(*args, **kwargs):
            out = original(*args, **kwargs)
            live[0] = True
            return out

        entries_module.prepare_entry = scored
        live[0] = action is not _submit_new  # render: from the start
        action()
        os._exit(0)

    p = multiprocessing.get_context("fork").Process(target=child)
    p.start()
    p.join(timeout=600)
    return p.exitcode


_ARGS: dict = {}


def _submit_new():
    submit(_ARGS["predictions"], _ARGS["meta"], leaderboard=_ARGS["lb"], entry="race", overwrite=True)


def _render():
    render_leaderboard(_ARGS["lb"])


@pytest.mark.parametrize("action", [_submit_new, _render], ids=["submit-overwrite", "render"])
def test_a_kill_at_any_step_leaves_the_old_or_the_new_entry(action, preds, tmp_path):
    predictions, metas = preds
    template = tmp_path / "template"
    submit(predictions, metas[0], leaderboard=template, entry="race")  # the old entry
    new = tmp_path / "new"
    shutil.copytree(template, new)
    submit(predictions, metas[1], leaderboard=new, entry="race", overwrite=True)
    entry = Path("bimacs-sim-mini-v1") / "race"
    old_files, new_files = snapshot(template / entry), snapshot(new / entry)
    assert old_files != new_files
    kills = 0
    for step in range(1, 200):
        lb = tmp_path / f"lb{step}"
        shutil.copytree(template, lb)
        if action is _render:  # tables to rewrite
            for readme in (lb / "README.md", lb / entry.parent / "README.md"):
                readme.write_text("stale\n")
        _ARGS.update(predictions=predictions, meta=metas[1], lb=lb)
        code = _killed_at(step, action, tmp_path / "err.txt")
        assert code in (0, KILLED), (tmp_path / "err.txt").read_text()
        report = verify(lb)
        if not (lb / entry).is_dir():
            assert not report.ok, f"kill before step {step}: verify passes without the entry"
        if not report.ok:  # what the kill left is reported, never a passing verify of fewer entries
            assert all("interrupted" in p or "out of date" in p for p in report.problems), report.text()
        render_leaderboard(lb)  # the next writer puts back what the kill hid and removes the leftovers
        stored = snapshot(lb / entry)
        assert stored in (old_files, new_files), f"kill before step {step}: {sorted(stored)}"
        assert _hidden(lb) == [], f"kill before step {step}"
        report = verify(lb)
        assert report.ok, f"kill before step {step}: {report.text()}"
        shutil.rmtree(lb)
        if code == 0:
            break
        kills += 1
    assert code == 0 and kills >= (8 if action is _submit_new else 2)


def test_an_entry_left_hidden_by_a_kill_is_reported_then_put_back(preds, tmp_path, capsys):
    """The state a kill between the two renames of ``submit --overwrite`` left: the entry only in ``.old-*``, a
    half-written ``.tmp-*`` folder and a README temporary file beside it."""
    predictions, metas = preds
    lb = tmp_path / "lb"
    submit(predictions, metas[0], leaderboard=lb, entry="race")
    ds = lb / "bimacs-sim-mini-v1"
    before = snapshot(ds / "race")
    os.rename(ds / "race", ds / ".old-race-1a2b3c4d")
    (ds / ".tmp-race-5e6f7a8b").mkdir()
    (ds / ".tmp-race-5e6f7a8b" / "meta.json").write_text("{")
    (lb / ".README.md.host.999999.0badc0de.tmp.md").write_text("half")
    assert main(["leaderboard", "verify", "--leaderboard", str(lb)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"{ds / '.old-race-1a2b3c4d'}: holds an entry an interrupted 'submit --overwrite' hid" in err
    assert f"{ds / '.tmp-race-5e6f7a8b'}: left by an interrupted write" in err
    assert ".README.md.host.999999.0badc0de.tmp.md: left by an interrupted write" in err
    # a submit without --overwrite finds the entry it would have replaced, and refuses
    assert main(["submit", str(predictions), "--meta", str(metas[1]), "--leaderboard", str(lb), "--entry", "race"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "race exists; pass --overwrite" in err
    assert snapshot(ds / "race") == before
    assert _hidden(lb) == []
    assert verify(lb).ok


@pytest.mark.parametrize("kind", ["blob", "folder", "link", "fifo", "linked-entry-file"])
def test_an_entry_folder_holds_exactly_its_files(kind, preds, tmp_path, capsys):
    """Issue 26, item 7: verify passed an entry folder holding a 50 MB blob, a link to /etc or a FIFO."""
    predictions, metas = preds
    lb = tmp_path / "lb"
    submit(predictions, metas[0], leaderboard=lb, entry="race")
    e_dir = lb / "bimacs-sim-mini-v1" / "race"
    odd = e_dir / "extra"
    if kind == "blob":
        odd.write_bytes(b"\0" * 1_000_000)
    elif kind == "folder":
        odd.mkdir()
    elif kind == "link":
        odd.symlink_to("/etc")
    elif kind == "fifo":
        os.mkfifo(odd)
    else:
        odd = e_dir / "meta.json"
        kept = tmp_path / "meta.json"
        os.rename(odd, kept)
        odd.symlink_to(kept)
    assert main(["leaderboard", "verify", "--leaderboard", str(lb)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    expected = "not a regular file" if kind == "linked-entry-file" else "not an entry file; an entry folder holds"
    assert f"{odd}: {expected}" in err


HUGE = 10**400  # a 401-digit JSON integer: math.isfinite overflowed on it


@pytest.mark.parametrize(
    "field, message",
    [
        ("latency_ms_median", "field 'latency_ms_median' must be a positive number of milliseconds"),
        ("validation", "field 'validation.1.top1_macro_f1' must be a finite number"),
        ("parameters", "field 'parameters' must be at most 1e+15"),
    ],
)
def test_a_401_digit_number_in_meta_is_refused_by_submit(field, message, preds, tmp_path, capsys):
    """Issue 26, items 10 and 15: an OverflowError traceback (latency, validation) or accepted (parameters)."""
    predictions, metas = preds
    meta = json.loads(metas[0].read_text())
    if field == "validation":
        meta["validation"]["1"]["top1_macro_f1"] = HUGE
    else:
        meta[field] = HUGE
    path = tmp_path / "huge.meta.json"
    path.write_text(json.dumps(meta))
    lb = tmp_path / "lb"
    assert main(["submit", str(predictions), "--meta", str(path), "--leaderboard", str(lb)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and f"{path}: {message}, got 1000" in err, err
    assert not lb.exists()


def test_a_401_digit_score_is_refused_by_verify_and_render(preds, tmp_path, capsys):
    predictions, metas = preds
    lb = tmp_path / "lb"
    submit(predictions, metas[0], leaderboard=lb, entry="race")
    scores = lb / "bimacs-sim-mini-v1" / "race" / "scores.json"
    doc = json.loads(scores.read_text())
    doc["top1_macro_f1"] = HUGE
    scores.write_text(json.dumps(doc))
    for command in ("verify", "render"):
        assert main(["leaderboard", command, "--leaderboard", str(lb)]) == 1
        err = capsys.readouterr().err
        assert "Traceback" not in err and f"{scores}: field 'top1_macro_f1' must be a number, got 1000" in err, err


# --- item 15 ---------------------------------------------------------------------------------------------------------


def test_no_entity_or_bidi_control_reaches_the_tables():
    from bimanual_bench.leaderboard.render import md_text

    assert md_text("&lt;script&gt;") == "\\&lt;script\\&gt;"  # shown as typed, not decoded into <script>
    assert md_text("a&#x202E;b") == "a\\&#x202E;b"
    assert md_text("abc\u202edef\u200bg") == "abcdefg"  # the raw override (and a zero-width space) dropped
    assert md_text("tab\tand\nnewline") == "tab and newline"


@pytest.mark.parametrize("name", ["readme.md", "con", "nul", "com1", "lpt9", "con.txt", "aux.tar.gz"])
def test_names_that_collide_on_other_file_systems_are_refused(name, preds, tmp_path, capsys):
    predictions, metas = preds
    lb = tmp_path / "lb"
    assert main(["submit", str(predictions), "--meta", str(metas[0]), "--leaderboard", str(lb), "--entry", name]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"entry name {name!r} is reserved" in err
    assert not lb.exists()


def test_a_dataset_that_is_a_path_reveals_nothing(preds, tmp_path, capsys):
    """``dataset: "/etc"`` with method ``passwd`` answered 'entry /etc/passwd exists'."""
    predictions, metas = preds
    meta = {**json.loads(metas[0].read_text()), "dataset": "/etc", "method": "passwd"}
    path = tmp_path / "etc.meta.json"
    path.write_text(json.dumps(meta))
    assert main(["submit", str(predictions), "--meta", str(path), "--leaderboard", str(tmp_path / "lb")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown dataset '/etc'; leaderboards exist for" in err
    assert "/etc/passwd" not in err


def test_a_fifo_entry_file_is_named_as_such_and_entry_folders_get_the_usual_mode(preds, tmp_path, capsys):
    predictions, metas = preds
    lb = tmp_path / "lb"
    submit(predictions, metas[0], leaderboard=lb, entry="race")
    e_dir = lb / "bimacs-sim-mini-v1" / "race"
    umask = os.umask(0)
    os.umask(umask)
    assert e_dir.stat().st_mode & 0o777 == 0o777 & ~umask  # was 0700 (mkdtemp's)
    (e_dir / "meta.json").unlink()
    os.mkfifo(e_dir / "meta.json")
    assert main(["leaderboard", "render", "--leaderboard", str(lb)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"{e_dir / 'meta.json'}: not a regular file" in err and "missing" not in err
