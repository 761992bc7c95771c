"""Entries of several runs (seeds), intervals and ties: stored, rendered, verified; one-run entries unchanged."""

from __future__ import annotations

import importlib.util
import json
import shutil

import numpy as np
import pytest
from builders import REPO
from test_leaderboard_submit import DATASET, META

from bimanual_bench.cli import main
from bimanual_bench.leaderboard import VerifyError, load_entries, make_submission, submit, verify
from bimanual_bench.leaderboard.render import ranks
from bimanual_bench.scoring import bootstrap as bs
from bimanual_bench.scoring import score


def _cells(text: str, entry: str) -> list[str]:
    """The cells of ``entry``'s row of the ranked table: rank, entry, method, preset, top-1, interval, vs, seeds."""
    line = next(line for line in text.splitlines() if line.startswith("|") and f"[{entry}]({entry}/)" in line)
    return [c.strip() for c in line.split("|")[1:-1]]


def _noisy(dataset, seed: int, skill: float) -> dict:
    """Scores that favour the true class by ``skill`` (deterministic per seed)."""
    rng = np.random.default_rng(seed)
    out = {}
    for k in dataset.keys:
        labels = dataset[k].labels.T  # [T, 2]
        s = rng.random((len(labels), 2, 14)).astype(np.float32)
        idx = np.maximum(labels, 0)[..., None]
        np.put_along_axis(s, idx, np.take_along_axis(s, idx, axis=-1) + skill, axis=-1)
        out[k] = s
    return out


@pytest.fixture(scope="module")
def board(sim_mini, tmp_path_factory):
    """Three entries: ``strong`` (3 runs), ``strong-twin`` (1 run, same skill), ``weak`` (1 run)."""
    tmp = tmp_path_factory.mktemp("seeds")
    lb = tmp / "lb"
    meta = {**META, "latency_ms_median": 1.0, "latency_ms_p95": 2.0}
    runs = [_noisy(sim_mini, s, 0.8) for s in (1, 2, 3)]
    sub = make_submission(runs, {**meta, "seeds": [1, 2, 3]}, tmp / "strong.npz", dataset=sim_mini)
    assert [p.name for p in sub.runs] == ["strong.npz", "strong.2.npz", "strong.3.npz"]
    assert sub.command.startswith(f"bimanual-bench submit {tmp / 'strong.npz'} {tmp / 'strong.2.npz'} ")
    assert (
        main(["submit", *map(str, sub.runs), "--meta", str(sub.meta), "--leaderboard", str(lb), "--entry", "strong"])
        == 0
    )
    twin = make_submission(_noisy(sim_mini, 4, 0.8), meta, tmp / "twin.npz", dataset=sim_mini)
    submit(twin.predictions, twin.meta, leaderboard=lb, entry="strong-twin", render=False)
    weak = make_submission(_noisy(sim_mini, 5, 0.3), meta, tmp / "weak.npz", dataset=sim_mini)
    assert (
        main(["submit", str(weak.predictions), "--meta", str(weak.meta), "--leaderboard", str(lb), "--entry", "weak"])
        == 0
    )
    return lb, runs


def test_several_runs_are_stored_and_scored_as_their_mean(board, sim_mini):
    lb, runs = board
    entry = lb / DATASET / "strong"
    assert sorted(p.name for p in entry.iterdir()) == [
        "meta.json",
        "predictions.2.npz",
        "predictions.3.npz",
        "predictions.npz",
        "scores.json",
    ]
    doc = json.loads((entry / "scores.json").read_text())
    per_run = [score(r, sim_mini).summary() for r in runs]
    top1 = [s["top1_macro_f1"] for s in per_run]
    assert doc["runs"] == 3 and len(doc["seed_runs"]) == 3
    assert doc["top1_macro_f1"] == pytest.approx(np.mean(top1), abs=1e-12)
    assert doc["top1_macro_f1_seed_std"] == pytest.approx(np.std(top1, ddof=1), abs=1e-12)
    assert doc["f1@50"] == pytest.approx(np.mean([s["f1@50"] for s in per_run]), abs=1e-12)
    assert [r["top1_macro_f1"] for r in doc["seed_runs"]] == top1
    assert [r["predictions"] for r in doc["seed_runs"]] == ["predictions.npz", "predictions.2.npz", "predictions.3.npz"]
    block = doc["bootstrap"]
    assert block["runs"] == 3 and block["resamples"] == bs.RESAMPLES and len(block["replicates"]) == bs.RESAMPLES
    lo, hi = block["interval"]
    assert lo < doc["top1_macro_f1"] < hi
    # a one-run entry keeps the old document, plus its interval
    single = json.loads((lb / DATASET / "weak" / "scores.json").read_text())
    assert "runs" not in single and "seed_runs" not in single and "bootstrap" in single


def test_table_shows_spread_interval_runs_and_shared_ranks(board):
    lb, _ = board
    entries = load_entries(lb)[DATASET]
    order, numbers, tests = ranks(entries)
    names = [e.name for e in order]
    assert set(names[:2]) == {"strong", "strong-twin"} and names[2] == "weak"
    assert tests[1] is not None and not tests[1]["significant"]  # two entries of the same skill: a tie
    assert tests[2]["significant"] and numbers == [1, 1, 3]
    text = (lb / DATASET / "README.md").read_text()
    doc = json.loads((lb / DATASET / "strong" / "scores.json").read_text())
    lo, hi = doc["bootstrap"]["interval"]
    strong = _cells(text, "strong")
    assert strong[4:6] == [f"{doc['top1_macro_f1']:.3f} ± {doc['top1_macro_f1_seed_std']:.3f}", f"{lo:.3f}–{hi:.3f}"]
    assert strong[0] == "1" and strong[7] == "3"
    second = _cells(text, names[1])
    assert second[0] == "1" and second[6].startswith("= -0.")  # the tie is marked and shares rank 1
    weak = _cells(text, "weak")
    assert weak[0] == "3" and weak[6].startswith("-0.") and weak[7] == "1"


def test_verify_rescores_every_run_and_its_interval(board, tmp_path, capsys):
    lb = tmp_path / "lb"
    shutil.copytree(board[0], lb)
    assert verify(lb).ok
    entry = lb / DATASET / "strong"
    # another run's file in place of run 3: that run's figures, the means and the interval all change
    shutil.copy(entry / "predictions.npz", entry / "predictions.3.npz")
    problems = "\n".join(verify(lb).problems)
    assert "seed_runs.2.top1_macro_f1" in problems and "top1_macro_f1:" in problems
    assert "bootstrap.interval" in problems
    (entry / "predictions.3.npz").unlink()  # one run fewer: the stored document describes three
    assert any("runs" in p for p in verify(lb).problems)
    shutil.copy(entry / "predictions.npz", entry / "predictions.5.npz")  # a gap
    assert any("not consecutive: missing ['predictions.3.npz', 'predictions.4.npz']" in p for p in verify(lb).problems)
    (entry / "predictions.5.npz").unlink()
    (entry / "predictions.x.npz").write_bytes(b"")
    assert any("predictions.x.npz: not an entry file" in p for p in verify(lb).problems)


def test_tampered_interval_fails_and_an_entry_without_one_still_verifies(board, tmp_path):
    lb = tmp_path / "lb"
    shutil.copytree(board[0], lb)
    path = lb / DATASET / "weak" / "scores.json"
    doc = json.loads(path.read_text())
    doc["bootstrap"]["interval"][0] -= 0.01
    path.write_text(json.dumps(doc, indent=2) + "\n")
    assert any("bootstrap.interval.0" in p for p in verify(lb).problems)
    del doc["bootstrap"]  # an entry stored before intervals: verified as stored, shown without one
    path.write_text(json.dumps(doc, indent=2) + "\n")
    assert any("out of date" in p for p in verify(lb).problems)  # the table changed: no interval for weak
    assert main(["leaderboard", "render", "--leaderboard", str(lb)]) == 0
    assert verify(lb).ok
    weak = _cells((lb / DATASET / "README.md").read_text(), "weak")
    assert weak[0] == "3" and weak[5:7] == ["–", "–"]  # no interval, no test: its own rank


def test_bad_run_lists_are_refused(board, sim_mini, tmp_path):
    with pytest.raises(Exception, match="1 to 20 results"):
        make_submission([], META, tmp_path / "x.npz", dataset=sim_mini)
    with pytest.raises(Exception, match="1 to 20 predictions files"):
        submit([], board[0] / DATASET / "weak" / "meta.json", leaderboard=tmp_path / "lb")


def _compare_tool():
    spec = importlib.util.spec_from_file_location("compare_entries", REPO / "tools" / "compare_entries.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_compare_entries_prints_intervals_and_paired_tests(board, tmp_path, capsys):
    lb = tmp_path / "lb"
    shutil.copytree(board[0], lb)
    path = lb / DATASET / "weak" / "scores.json"
    doc = json.loads(path.read_text())
    stored = doc.pop("bootstrap")
    path.write_text(json.dumps(doc))  # as an entry stored before intervals: computed from its predictions
    tool = _compare_tool()
    assert tool.load(lb / DATASET, "weak")["bootstrap"] == stored
    assert tool.main([str(lb / DATASET), "--against", "strong", "--entries", "strong-twin,weak"]) == 0
    rows = {line.split("|")[1].strip(): line for line in capsys.readouterr().out.splitlines()[2:]}
    strong = json.loads((lb / DATASET / "strong" / "scores.json").read_text())
    lo, hi = strong["bootstrap"]["interval"]
    assert (
        f"| 3 | {strong['top1_macro_f1']:.3f} ± {strong['top1_macro_f1_seed_std']:.3f} | {lo:.3f}–{hi:.3f} |"
        in (rows["strong"])
    )
    assert rows["strong-twin"].rstrip(" |").split(": ")[-1].startswith("not significant")
    test = bs.paired_test(strong["bootstrap"]["replicates"], stored["replicates"])
    assert f"({test['interval'][0]:+.3f}, {test['interval'][1]:+.3f}): significant" in rows["weak"]


def test_malformed_seed_and_interval_fields_are_named(board, tmp_path):
    lb = tmp_path / "lb"
    shutil.copytree(board[0], lb)
    path = lb / DATASET / "strong" / "scores.json"
    doc = json.loads(path.read_text())
    doc["bootstrap"]["interval"] = "wide"
    del doc["top1_macro_f1_seed_std"]
    path.write_text(json.dumps(doc))
    with pytest.raises(VerifyError) as err:
        load_entries(lb)
    assert "field 'bootstrap.interval' must be two numbers [low, high], got 'wide'" in str(err.value)
    assert "field 'top1_macro_f1_seed_std' must be a number for an entry of 3 runs" in str(err.value)
    problems = verify(lb).problems  # each reported once, no traceback from the tables
    assert any("bootstrap.interval" in p for p in problems)
