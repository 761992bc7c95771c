"""The robustness track on the leaderboard (issue 27): add-robustness, verify's re-scoring, the table and figure."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from test_leaderboard_submit import META, CountingAgent

from bimanual_bench import evaluate, load_dataset
from bimanual_bench import robustness as rb
from bimanual_bench.cli import main
from bimanual_bench.leaderboard import make_submission, submit, verify
from bimanual_bench.leaderboard.entries import add_robustness
from bimanual_bench.leaderboard.robustness import FIGURE
from bimanual_bench.scoring.robustness import ALL_CELLS, CLEAN

MINI = "bimacs-sim-mini-v2"


def _track(dataset, seed: int, *, hashes=None) -> rb.RobustnessPredictions:
    """Every cell: the counting agent's top-1 with a share of frames replaced at random, more at higher cells."""
    top1 = _BASE[dataset.content_hash]
    rng = np.random.default_rng(seed)
    cells = {}
    for i, c in enumerate(ALL_CELLS):
        t = top1.copy()
        flip = rng.random(t.shape) < 0.01 * (i % 6)
        t[flip] = rng.integers(0, 14, int(flip.sum()))
        h = dataset.content_hash if c == CLEAN else (hashes or {}).get(c, f"{i:064x}")
        cells[c] = (h, t.astype(np.uint8))
    return rb.RobustnessPredictions(dataset.id, dataset.content_hash, dataset.keys, dataset.num_frames, cells)


_BASE: dict[str, np.ndarray] = {}


@pytest.fixture(scope="module")
def board_template(tmp_path_factory):
    dataset = load_dataset(MINI, progress=False)
    tmp = tmp_path_factory.mktemp("rob")
    result = evaluate(CountingAgent(), dataset, progress=False)
    _BASE[dataset.content_hash] = rb.from_predictions(result.predictions, dataset).cells[CLEAN][1]
    sub = make_submission(result, {**META, "dataset": MINI}, tmp / "sub.npz", dataset=dataset)
    lb = tmp / "lb"
    for name in ("reference", "other"):
        submit(sub.predictions, sub.meta, leaderboard=lb, entry=name)
    rb.save(tmp / "ref.npz", _track(dataset, 0))
    rb.save(tmp / "other.npz", _track(dataset, 1))
    return lb, tmp, dataset


@pytest.fixture
def board(board_template, tmp_path):
    lb, src, dataset = board_template
    shutil.copytree(lb, tmp_path / "lb")
    return tmp_path / "lb", src, dataset


def test_added_robustness_renders_the_table_and_figure_and_verifies(board, capsys):
    lb, src, dataset = board
    rc = main(
        ["leaderboard", "add-robustness", str(lb / MINI / "reference"), str(src / "ref.npz"), "--augmentation", "none"]
    )
    assert rc == 0 and "51 cells" in capsys.readouterr().out
    add_robustness(lb / MINI / "other", src / "other.npz", augmentation="noise model x 2 in training", dataset=dataset)
    readme = (lb / MINI / "README.md").read_text()
    assert "## Robustness" in readme and f"]({FIGURE})" in readme
    section = readme.split("## Robustness", 1)[1]
    row = next(line for line in section.splitlines() if line.startswith("| reference "))
    assert "| 100.0 |" in row  # the normaliser's own mCE
    figure = (lb / MINI / FIGURE).read_text()
    assert figure.startswith("<?xml") and "lost-hands" in figure
    report = verify(lb)
    assert report.ok, report.text()
    doc = json.loads((lb / MINI / "other" / "robustness.json").read_text())
    stored = doc["cells"]["lost-hands/s3"]["top1_macro_f1"]
    mine = rb.load(lb / MINI / "other" / "robustness.npz").scores(dataset)["lost-hands/s3"]["top1_macro_f1"]
    assert stored == pytest.approx(mine, abs=1e-6)


def test_verify_reports_a_tampered_cell_score(board):
    lb, src, dataset = board
    add_robustness(lb / MINI / "reference", src / "ref.npz", augmentation="none", dataset=dataset)
    path = lb / MINI / "reference" / "robustness.json"
    doc = json.loads(path.read_text())
    doc["cells"]["depth-jitter/s2"]["top1_macro_f1"] += 0.01
    path.write_text(json.dumps(doc))
    report = verify(lb)
    assert not report.ok and any("robustness.json" in p and "depth-jitter/s2" in p for p in report.problems)


def test_verify_reports_a_lone_robustness_file(board):
    lb, src, dataset = board
    add_robustness(lb / MINI / "reference", src / "ref.npz", augmentation="none", dataset=dataset)
    (lb / MINI / "reference" / "robustness.json").unlink()
    report = verify(lb)
    assert not report.ok and any("holds robustness.npz without" in p for p in report.problems)


def test_cells_from_other_corrupted_sets_are_refused(board):
    lb, src, dataset = board
    add_robustness(lb / MINI / "reference", src / "ref.npz", augmentation="none", dataset=dataset)
    rb.save(src / "foreign.npz", _track(dataset, 2, hashes={"frame-rate/s4": "e" * 64}))
    with pytest.raises(rb.RobustnessError, match="cell frame-rate/s4 was made from a set of content hash eeee"):
        add_robustness(lb / MINI / "other", src / "foreign.npz", augmentation="none", dataset=dataset)
    assert not (lb / MINI / "other" / "robustness.json").exists()


def test_an_incomplete_track_or_no_declaration_is_refused(board):
    lb, src, dataset = board
    full = rb.load(src / "ref.npz")
    part = rb.RobustnessPredictions(
        full.dataset, full.content_hash, full.keys, full.num_frames, {c: full.cells[c] for c in ALL_CELLS[:10]}
    )
    rb.save(src / "part.npz", part)
    with pytest.raises(rb.RobustnessError, match="41 of the track's 51 cells missing"):
        add_robustness(lb / MINI / "other", src / "part.npz", augmentation="none", dataset=dataset)
    with pytest.raises(rb.RobustnessError, match="augmentation: declare"):
        add_robustness(lb / MINI / "other", src / "ref.npz", augmentation=" ", dataset=dataset)


def test_the_score_command_prints_mce_against_the_normaliser(board, capsys):
    lb, src, dataset = board
    add_robustness(lb / MINI / "reference", src / "ref.npz", augmentation="none", dataset=dataset)
    rc = main(["robustness", str(src / "other.npz"), "--normaliser", str(lb / MINI / "reference")])
    out = capsys.readouterr().out
    assert rc == 0 and "mCE" in out and "relative mCE" in out and "| lost-hands" in out
    rc = main(["robustness", str(src / "ref.npz"), "--normaliser", str(lb / MINI / "reference")])
    assert "mCE 100.0" in capsys.readouterr().out


def test_submit_stores_the_robustness_track_with_the_entry(board_template, tmp_path):
    lb, src, dataset = board_template
    result = evaluate(CountingAgent(), dataset, progress=False)
    sub = make_submission(result, {**META, "dataset": MINI}, tmp_path / "sub.npz", dataset=dataset)
    entry = submit(
        sub.predictions,
        sub.meta,
        leaderboard=tmp_path / "lb",
        entry="reference",
        robustness=src / "ref.npz",
        augmentation="none",
    )
    assert {p.name for p in entry.path.iterdir()} >= {"robustness.npz", "robustness.json"}
    assert "## Robustness" in (tmp_path / "lb" / MINI / "README.md").read_text()
    assert verify(tmp_path / "lb").ok


def test_an_entry_on_the_track_declares_its_augmentation_in_meta(board):
    lb, src, dataset = board
    add_robustness(lb / MINI / "reference", src / "ref.npz", augmentation="none", dataset=dataset)
    path = lb / MINI / "reference" / "meta.json"
    meta = json.loads(path.read_text())
    assert meta["augmentation"] == "none"
    del meta["augmentation"]
    path.write_text(json.dumps(meta, indent=2) + "\n")
    report = verify(lb)
    assert any("declares its 'augmentation'" in p for p in report.problems)
