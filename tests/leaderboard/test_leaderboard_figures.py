"""The leaderboard's figures: deterministic SVG from the scores, embedded in the READMEs, checked by verify."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from builders import board_copy
from site_helpers import LEADERBOARDS
from test_leaderboard_submit import DATASET
from test_leaderboard_verify import entry_template  # noqa: F401 (a fixture)

from bimanual_bench.leaderboard import load_entries, render_leaderboard, verify
from bimanual_bench.leaderboard.figures import FIGURES, FIGURES_DIR, figure_svgs, made_with
from bimanual_bench.leaderboard.render import ranked
from bimanual_bench.leaderboard.views import pareto_front, per_class, per_fold


@pytest.fixture(scope="module")
def committed():
    return load_entries(LEADERBOARDS)


def test_a_several_run_entry_shows_the_mean_over_its_runs(committed):
    entry = next(e for e in committed["bimacs-sim-v2"] if e.name == "reference")
    runs = entry.scores["seed_runs"]
    assert len(runs) == 3
    expected = np.mean([r["top1"]["per_class"]["retreat"]["f1"] for r in runs])
    assert per_class(entry.scores)["retreat"]["f1"] == pytest.approx(expected, abs=1e-12)
    assert 0.2 < expected < 0.3
    assert per_fold(entry.scores)["6"]["top3_macro_f1"] == pytest.approx(
        np.mean([r["per_fold"]["6"]["top3_macro_f1"] for r in runs]), abs=1e-12
    )


def test_figures_are_deterministic_svg(committed):
    entries = ranked(committed["bimacs-sim-v2"])
    first, second = figure_svgs("bimacs-sim-v2", entries), figure_svgs("bimacs-sim-v2", entries)
    assert first == second and set(first) == set(FIGURES)
    for name, svg in first.items():
        assert svg.startswith("<?xml") and "<svg" in svg, name
        assert "<dc:date>" not in svg, f"{name}: the SVG carries a date"
        assert made_with(svg) is not None
    assert "paper, Table I (real data)" in first["per-class-f1.svg"]
    assert all(e.name in first["f1-latency.svg"] for e in entries)


def test_the_pareto_front():
    points = [(0.16, 0.69), (0.6, 0.67), (1.4, 0.675), (1.95, 0.704), (3.75, 0.722), (2.8, 0.70)]
    assert pareto_front(points) == [0, 3, 4]
    assert pareto_front([(1.0, 0.5), (1.0, 0.5)]) == [0, 1]  # equal points beat neither


def test_the_committed_figures_are_embedded_and_current(committed):
    for ds in committed:
        readme = (LEADERBOARDS / ds / "README.md").read_text()
        svgs = figure_svgs(ds, ranked(committed[ds]))
        for name, caption in FIGURES.items():
            assert f"![{caption}]({FIGURES_DIR}/{name})" in readme, f"{ds}/README.md does not embed {name}"
            assert (LEADERBOARDS / ds / FIGURES_DIR / name).read_text() == svgs[name], f"{ds}/{name} is stale"


@pytest.fixture
def rendered(entry_template, tmp_path):  # noqa: F811 (the fixture imported above)
    """A rendered leaderboard of one entry of the mini dataset (cheap to re-score)."""
    return board_copy(entry_template, tmp_path)


def test_verify_finds_a_changed_figure(rendered):
    path = rendered / DATASET / FIGURES_DIR / "segmental.svg"
    path.write_text(path.read_text().replace("segmental F1@50", "segmental F1@5O", 1))
    problems = [p for p in verify(rendered).problems if "_figures" in p]
    assert problems == [f"{path}: out of date; run 'bimanual-bench leaderboard render'"]


def test_verify_names_the_matplotlib_version_of_a_figure(rendered):
    path = rendered / DATASET / FIGURES_DIR / "f1-latency.svg"
    mine = made_with(path.read_text())
    path.write_text(path.read_text().replace(f"Matplotlib v{mine}", "Matplotlib v3.7.0"))
    (problem,) = [p for p in verify(rendered).problems if "_figures" in p]
    assert problem.startswith(f"{path}: made with Matplotlib 3.7.0, this machine has {mine}")


def test_verify_finds_a_missing_and_a_stray_figure_and_render_mends_both(rendered):
    folder = rendered / DATASET / FIGURES_DIR
    (folder / "per-class-f1.svg").unlink()
    shutil.copy(folder / "segmental.svg", folder / "old-figure.svg")
    problems = sorted(p for p in verify(rendered).problems if "_figures" in p)
    assert problems == [
        f"{folder / 'old-figure.svg'}: not made by 'bimanual-bench leaderboard render' (a figure it no longer "
        "draws); run it to remove the file",
        f"{folder / 'per-class-f1.svg'}: missing; run 'bimanual-bench leaderboard render'",
    ]
    render_leaderboard(rendered)
    assert sorted(p.name for p in folder.iterdir()) == sorted(FIGURES)
    assert not [p for p in verify(rendered).problems if "_figures" in p or "README" in p]


def test_submit_renders_the_figures_which_are_no_entry(rendered):
    assert sorted(p.name for p in (rendered / DATASET / FIGURES_DIR).iterdir()) == sorted(FIGURES)
    assert [e.name for e in load_entries(rendered)[DATASET]] == ["counting"]
    assert verify(rendered).ok
    doc = json.loads((rendered / DATASET / "counting" / "scores.json").read_text())
    assert f"{doc['top1_macro_f1']:.3f}" in (rendered / DATASET / "README.md").read_text()
