"""``leaderboard verify``: tampered scores, missing or replaced files, stale tables, empty and absent folders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from builders import REPO, board_copy
from test_leaderboard_submit import DATASET, META, CountingAgent

from bimanual_bench import evaluate, load_dataset
from bimanual_bench.cli import main
from bimanual_bench.leaderboard import RULES, make_submission, render_leaderboard, submit, verify


@pytest.fixture(scope="module")
def entry_template(tmp_path_factory):
    """A leaderboard with one valid entry, copied fresh for every test."""
    dataset = load_dataset(DATASET, progress=False)
    result = evaluate(CountingAgent(), dataset, progress=False)
    tmp = tmp_path_factory.mktemp("verify")
    sub = make_submission(result, META, tmp / "sub.npz", dataset=dataset)
    lb = tmp / "lb"
    submit(sub.predictions, sub.meta, leaderboard=lb, entry="counting")
    return lb


@pytest.fixture
def board(entry_template, tmp_path):
    return board_copy(entry_template, tmp_path)


def _run_verify(lb: Path, capsys) -> tuple[int, str]:
    rc = main(["leaderboard", "verify", "--leaderboard", str(lb)])
    out = capsys.readouterr()
    return rc, out.out + out.err


def test_valid_board_verifies(board, capsys):
    rc, text = _run_verify(board, capsys)
    assert rc == 0 and "1 entr" in text and "match" in text


def test_tampered_scores_fail(board, capsys):
    path = board / DATASET / "counting" / "scores.json"
    doc = json.loads(path.read_text())
    doc["top1_macro_f1"] += 0.01
    path.write_text(json.dumps(doc, indent=2) + "\n")
    rc, text = _run_verify(board, capsys)
    assert rc == 1 and "scores.json" in text and "top1_macro_f1" in text


def test_tampered_nested_score_fails(board):
    path = board / DATASET / "counting" / "scores.json"
    doc = json.loads(path.read_text())
    doc["per_fold"]["3"]["top3_macro_f1"] = 0.99
    path.write_text(json.dumps(doc))
    report = verify(board)
    assert not report.ok and any("per_fold.3.top3_macro_f1" in p for p in report.problems)


def test_a_field_the_scorer_does_not_produce_fails(board):
    path = board / DATASET / "counting" / "scores.json"
    doc = json.loads(path.read_text())
    assert "bonus" not in doc["top1"]["per_class"]["idle"]
    doc["top1"]["per_class"]["idle"]["bonus"] = 1.0
    path.write_text(json.dumps(doc))
    report = verify(board)
    assert not report.ok
    assert report.problems == [f"{path}: top1.per_class.idle.bonus: not produced by the scorer"]


@pytest.mark.parametrize("name", ["predictions.npz", "meta.json", "scores.json"])
def test_missing_file_fails(board, name, capsys):
    (board / DATASET / "counting" / name).unlink()
    rc, text = _run_verify(board, capsys)
    assert rc == 1 and "missing file(s)" in text and name in text


def test_replaced_predictions_fail(board):
    path = board / DATASET / "counting" / "predictions.npz"
    with np.load(path) as z:
        arrays = {k: z[k].copy() for k in z.files}
    arrays["top3"][:50, 0, 0] = (arrays["top3"][:50, 0, 0] + 1) % 14  # still valid: its places 2-3 are empty (ties)
    assert (arrays["top3"][:50, 0, 1:] == 255).all()
    np.savez_compressed(path, **arrays)
    report = verify(board)
    assert not report.ok and any("predictions_sha256" in p for p in report.problems)


def test_changed_latency_in_meta_fails(board):
    path = board / DATASET / "counting" / "meta.json"
    meta = json.loads(path.read_text())
    meta["latency_ms_median"] = meta["latency_ms_p95"]
    path.write_text(json.dumps(meta))
    report = verify(board)
    assert any("latency_ms_median" in p for p in report.problems)


def test_stale_table_fails_until_rendered(board):
    readme = board / DATASET / "README.md"
    readme.write_text(readme.read_text().replace("counting", "renamed"))
    report = verify(board)
    assert any("out of date" in p for p in report.problems)
    render_leaderboard(board)
    assert verify(board).ok


def test_empty_leaderboards_verify_cleanly_and_an_absent_one_fails(tmp_path, capsys):
    rc, text = _run_verify(tmp_path / "absent", capsys)  # a mistyped path in CI must not pass (issue 26, item 7)
    assert rc == 1 and f"{tmp_path / 'absent'}: does not exist; expected a leaderboard folder" in text
    (tmp_path / "a-file").write_text("x")
    rc, text = _run_verify(tmp_path / "a-file", capsys)
    assert rc == 1 and f"{tmp_path / 'a-file'}: is not a folder; expected a leaderboard folder" in text
    (tmp_path / "empty" / "bimacs-sim-v1").mkdir(parents=True)
    rc, text = _run_verify(tmp_path / "empty", capsys)
    assert rc == 0 and "nothing to verify" in text
    assert main(["leaderboard", "render", "--leaderboard", str(tmp_path / "empty")]) == 0
    assert RULES in (tmp_path / "empty" / "README.md").read_text()
    rc, _ = _run_verify(tmp_path / "empty", capsys)
    assert rc == 0


@pytest.mark.slow
def test_committed_leaderboards_verify():
    """The repository's leaderboards/: rules in the rendered index, every entry re-scores (none yet is fine)."""
    index = REPO / "leaderboards" / "README.md"
    assert index.is_file() and RULES in index.read_text()
    report = verify(REPO / "leaderboards")
    assert report.ok, report.text()
