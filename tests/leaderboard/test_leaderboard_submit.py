"""Submissions end to end on bimacs-sim-mini-v1: round trip, every kind of bad submission, overwrite, entry size."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from builders import submission_meta

from bimanual_bench import evaluate
from bimanual_bench.cli import main
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.leaderboard import (
    MAX_ENTRY_BYTES,
    RULES,
    load_entries,
    make_submission,
    submit,
    verify,
)
from bimanual_bench.leaderboard import entries as entries_module
from bimanual_bench.scoring import score

DATASET = "bimacs-sim-mini-v1"
FULL_FRAMES = 220_590  # labelled frames of bimacs-sim-v1


class CountingAgent:
    """Deterministic, with many ties: one-hot on the node count (right) and edge count (left)."""

    def act(self, obs, info):
        scores = np.zeros((2, 14), np.float32)
        scores[0, len(obs.nodes) % 14] = 1.0
        scores[1, (len(obs.edges) + 3) % 14] = 1.0
        return scores


META = submission_meta(
    "Counting agent",
    "One-hot scores from the node and edge counts of the current scene graph.",
    "https://example.org/counting",
)


@pytest.fixture(scope="module")
def result(sim_mini):
    return evaluate(CountingAgent(), sim_mini, progress=False)


@pytest.fixture(scope="module")
def submission(result, sim_mini, tmp_path_factory):
    return make_submission(result, META, tmp_path_factory.mktemp("sub") / "counting.npz", dataset=sim_mini)


def snapshot(root: Path) -> dict[str, str]:
    """Every file under ``root`` with its content hash (folders too, as empty strings)."""
    if not root.exists():
        return {}
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
        for p in sorted(root.rglob("*"))
    }


@pytest.fixture
def board(tmp_path, submission):
    """A leaderboard folder that already holds one valid entry."""
    lb = tmp_path / "leaderboards"
    submit(submission.predictions, submission.meta, leaderboard=lb, entry="first")
    return lb


def test_round_trip_submit_render_verify(tmp_path, submission, result, sim_mini):
    meta = json.loads(submission.meta.read_text())
    assert meta["latency_ms_median"] == result.latency_ms_median and meta["latency_ms_p95"] == result.latency_ms_p95
    assert meta["dataset"] == DATASET and meta["content_hash"] == sim_mini.content_hash
    lb = tmp_path / "lb"
    rc = main(["submit", str(submission.predictions), "--meta", str(submission.meta), "--leaderboard", str(lb)])
    assert rc == 0
    entry = lb / DATASET / "counting-agent"
    assert sorted(p.name for p in entry.iterdir()) == ["meta.json", "predictions.npz", "scores.json"]
    stored = json.loads((entry / "scores.json").read_text())
    official = score(result.predictions, sim_mini).to_dict()
    for key, value in official.items():  # top-3 storage re-scores exactly like the full float32 scores
        assert stored[key] == value, key
    for key in ("top1_macro_f1", "top3_macro_f1", "f1@10", "f1@25", "f1@50", "latency_ms_median"):
        assert isinstance(stored[key], float)
    assert stored["latency_ms_median"] == result.latency_ms_median
    assert main(["leaderboard", "render", "--leaderboard", str(lb)]) == 0
    table = (lb / DATASET / "README.md").read_text()
    assert "counting-agent" in table and "per-sequence" in table and "relations" in table
    assert f"{stored['top1_macro_f1']:.3f}" in table
    index = (lb / "README.md").read_text()
    assert RULES in index and DATASET in index
    assert main(["leaderboard", "verify", "--leaderboard", str(lb)]) == 0
    assert verify(lb).entries == [f"{DATASET}/counting-agent"]


def test_code_kept_in_the_repository_is_linked_relatively(tmp_path, submission):
    meta = json.loads(submission.meta.read_text())
    meta["code"] = "baselines/graph_network"
    path = tmp_path / "in-repo.json"
    path.write_text(json.dumps(meta))
    lb = tmp_path / "lb"
    submit(submission.predictions, path, leaderboard=lb, entry="in-repo")
    table = (lb / DATASET / "README.md").read_text()
    assert "[Counting agent](../../baselines/graph_network)" in table


def test_the_preset_is_shown_and_must_be_a_string(tmp_path, submission):
    meta = json.loads(submission.meta.read_text())
    lb = tmp_path / "lb"
    submit(submission.predictions, submission.meta, leaderboard=lb, entry="no-preset")
    path = tmp_path / "preset.json"
    path.write_text(json.dumps({**meta, "preset": "cpu"}))
    submit(submission.predictions, path, leaderboard=lb, entry="with-preset")
    lines = (lb / DATASET / "README.md").read_text().splitlines()
    rows = {line.split("|")[2].strip(): line.split("|") for line in lines if "-preset/)" in line}
    header = next(line for line in lines if "| method" in line)
    column = [c.strip() for c in header.split("|")].index("preset")
    assert rows["[with-preset](with-preset/)"][column].strip() == "cpu"
    assert rows["[no-preset](no-preset/)"][column].strip() == "–"
    path.write_text(json.dumps({**meta, "preset": 3}))
    with pytest.raises(BimanualBenchError, match="preset"):
        submit(submission.predictions, path, leaderboard=lb, entry="bad-preset")


def test_full_scores_from_evaluate_submit_directly(tmp_path, result, submission):
    full = tmp_path / "full.npz"
    result.save(full)
    entry = submit(full, submission.meta, leaderboard=tmp_path / "lb", entry="full")
    compact = submit(submission.predictions, submission.meta, leaderboard=tmp_path / "lb", entry="compact")
    drop = ("entry", "predictions_sha256")
    assert {k: v for k, v in entry.scores.items() if k not in drop} == {
        k: v for k, v in compact.scores.items() if k not in drop
    }


def test_ranking_and_overwrite(board, submission, tmp_path):
    with pytest.raises(BimanualBenchError, match="exists; pass --overwrite"):
        submit(submission.predictions, submission.meta, leaderboard=board, entry="first")
    meta = json.loads(submission.meta.read_text())
    meta["description"] = "Replaced."
    path = tmp_path / "replaced.json"
    path.write_text(json.dumps(meta))
    submit(submission.predictions, path, leaderboard=board, entry="first", overwrite=True)
    assert json.loads((board / DATASET / "first" / "meta.json").read_text())["description"] == "Replaced."
    assert not [p for p in (board / DATASET).iterdir() if p.name.startswith(".")]  # no temporary folders left
    assert verify(board).ok


def _compact_arrays(submission) -> dict[str, np.ndarray]:
    with np.load(submission.predictions) as z:
        return {k: z[k].copy() for k in z.files}


def _write(tmp_path: Path, arrays: dict, name="bad.npz") -> Path:
    path = tmp_path / name
    np.savez_compressed(path, **arrays)
    return path


def _drop_rows(arrays, mask):
    return {k: (v[~mask] if v.ndim and k in ("recording", "frame", "top3", "scores") else v) for k, v in arrays.items()}


def _bad_predictions(kind: str, submission, tmp_path: Path, result) -> Path:
    a = _compact_arrays(submission)
    if kind == "truncated":
        data = submission.predictions.read_bytes()
        path = tmp_path / "truncated.npz"
        path.write_bytes(data[: len(data) // 2])
        return path
    if kind == "not-npz":
        path = tmp_path / "notes.npz"
        path.write_text("recording,frame,action\n")
        return path
    if kind == "wrong-dtype":
        a["top3"] = a["top3"].astype(np.int64)
    elif kind == "wrong-dtype-scores":
        a["scores"] = np.zeros((len(a["frame"]), 2, 14), np.float32)
        del a["top3"]
    elif kind == "missing-recording":
        a = _drop_rows(a, a["recording"] == 5)
    elif kind == "duplicated-frame":
        for k in ("recording", "frame", "top3"):
            a[k] = np.concatenate([a[k], a[k][10:11]])
    elif kind == "nan-scores":
        s = np.zeros((len(a["frame"]), 2, 14), np.float16)
        s[7, 1, 3] = np.nan
        a["scores"] = s
        del a["top3"]
    elif kind == "nan-full-scores":
        preds = {k: v.copy() for k, v in result.predictions.items()}
        preds[next(iter(preds))][4, 0, 2] = np.nan
        path = tmp_path / "nan_full.npz"
        np.savez_compressed(path, **preds)
        return path
    elif kind == "out-of-range-id":
        a["top3"][3, 0, 1] = 14
    elif kind == "foreign-hash":
        a["content_hash"] = np.array("f" * 64)
    else:
        raise AssertionError(kind)
    return _write(tmp_path, a)


BAD_PREDICTIONS = {
    "truncated": "not a readable .npz",
    "not-npz": "not an .npz file",
    "wrong-dtype": "dtype int64, expected uint8",
    "wrong-dtype-scores": "dtype float32, expected float16",
    "missing-recording": "missing recording subject_1/",
    "duplicated-frame": "duplicated frame",
    "nan-scores": "NaN",
    "nan-full-scores": "NaN",
    "out-of-range-id": "out-of-range action id 14",
    "foreign-hash": "foreign dataset hash",
}


@pytest.mark.parametrize("kind", sorted(BAD_PREDICTIONS))
def test_bad_predictions_are_rejected_and_nothing_changes(kind, board, submission, tmp_path, result, capsys):
    path = _bad_predictions(kind, submission, tmp_path, result)
    before = snapshot(board)
    args = ["submit", str(path), "--meta", str(submission.meta), "--leaderboard", str(board), "--entry", "bad"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("bimanual-bench: error:") and BAD_PREDICTIONS[kind] in err, err
    assert "Traceback" not in err
    assert snapshot(board) == before


def _bad_meta(kind: str, submission) -> dict:
    meta = json.loads(submission.meta.read_text())
    if kind == "missing-fields":
        del meta["parameters"], meta["seeds"]
    elif kind == "foreign-hash":
        meta["content_hash"] = "0" * 64
    elif kind == "missing-input":
        del meta["inputs"]["rgb"]
    elif kind == "missing-fold":
        del meta["validation"]["4"]
    elif kind == "bad-link":
        meta["code"] = "ftp://example.org/code"
    elif kind == "escaping-path":
        meta["code"] = "baselines/../../etc"
    elif kind == "unknown-field":
        meta["paramters"] = 3
    elif kind == "unknown-dataset":
        meta["dataset"] = "bimacs-sim-v0"
    else:
        raise AssertionError(kind)
    return meta


BAD_META = {
    "missing-fields": "missing metadata field(s) ['parameters', 'seeds']",
    "foreign-hash": "foreign dataset hash",
    "missing-input": "lacks ['rgb']",
    "missing-fold": "lacks fold(s) ['4']",
    "bad-link": "field 'code' must be an http(s):// link or a path inside this repository",
    "escaping-path": "field 'code' must be an http(s):// link or a path inside this repository",
    "unknown-field": "unknown metadata field(s) ['paramters']",
    "unknown-dataset": "unknown dataset 'bimacs-sim-v0'",
}


@pytest.mark.parametrize("kind", sorted(BAD_META))
def test_bad_metadata_is_rejected_and_nothing_changes(kind, board, submission, tmp_path, capsys):
    meta = tmp_path / "meta.json"
    meta.write_text(json.dumps(_bad_meta(kind, submission)))
    before = snapshot(board)
    args = ["submit", str(submission.predictions), "--meta", str(meta), "--leaderboard", str(board)]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert BAD_META[kind] in err, err
    assert snapshot(board) == before


def test_unreadable_metadata_and_absent_leaderboard_stay_absent(submission, tmp_path, capsys):
    meta = tmp_path / "meta.json"
    meta.write_text("{not json")
    lb = tmp_path / "absent"
    assert main(["submit", str(submission.predictions), "--meta", str(meta), "--leaderboard", str(lb)]) == 1
    assert "not valid JSON" in capsys.readouterr().err
    assert not lb.exists()


def test_oversized_entry_is_rejected(board, submission, monkeypatch):
    monkeypatch.setattr(entries_module, "MAX_ENTRY_BYTES", 1000)
    before = snapshot(board)
    with pytest.raises(BimanualBenchError, match="exceeds the"):
        submit(submission.predictions, submission.meta, leaderboard=board, entry="big")
    assert snapshot(board) == before


def test_entry_size_fits_the_limit_for_the_full_dataset(sim_mini, submission, tmp_path):
    """Random top-3 ids compress worst; scaled from the mini dataset to bimacs-sim-v1's 220,590 frames."""
    rng = np.random.default_rng(0)
    preds = {k: rng.random((sim_mini[k].num_frames, 2, 14), dtype=np.float32) for k in sim_mini.keys}
    meta = dict(json.loads(submission.meta.read_text()))
    sub = make_submission(preds, meta, tmp_path / "random.npz", dataset=sim_mini)
    entry = submit(sub.predictions, sub.meta, leaderboard=tmp_path / "lb", entry="random")
    rows = int(sim_mini.num_frames.sum())
    npz = (entry.path / "predictions.npz").stat().st_size
    others = sum((entry.path / f).stat().st_size for f in ("meta.json", "scores.json"))
    projected = npz / rows * FULL_FRAMES + others
    assert projected < MAX_ENTRY_BYTES / 2, projected
    assert load_entries(tmp_path / "lb")[DATASET][0].name == "random"


def test_readme_two_commands_work(tmp_path, monkeypatch, sim_mini):
    """The index README's recipe, with a small agent on the mini dataset, gives a verified entry."""
    from bimanual_bench.leaderboard.render import HOW_TO_SUBMIT

    code = HOW_TO_SUBMIT.split("```python\n", 1)[1].split("```", 1)[0]
    command = HOW_TO_SUBMIT.split("```sh\n", 1)[1].split("```", 1)[0].split()
    code = code.replace('"bimacs-sim-v2"', repr(DATASET)).replace("MyAgent()", "CountingAgent()")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README", "exec"), {"CountingAgent": CountingAgent})
    assert command[0] == "bimanual-bench" and main(command[1:]) == 0
    report = verify(tmp_path / "leaderboards")
    assert report.ok and report.entries == [f"{DATASET}/my-method"]
