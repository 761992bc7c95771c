"""Issue #28, a newcomer's first hour: the documented observation layout against the code, the per-fold submission
path, practice boards, the per-fold print, and the small command-line fixes (items 3 and 5-10)."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest
import tomllib
from builders import REPO

from bimanual_bench import evaluate, vocab
from bimanual_bench.cli import main
from bimanual_bench.env import BimanualActionsEnv
from bimanual_bench.graphs import CONTEXT_NODES, INSTANCE_BOX_FEATURES
from bimanual_bench.leaderboard import MetadataError, make_submission, submit, verify
from bimanual_bench.registry import SPECS
from bimanual_bench.splits import FOLDS

CLASSIFIER = REPO / "docs" / "classifier.md"
DATASET = "bimacs-sim-mini-v1"
META = {
    "method": "Oracle",
    "description": "The labels as one-hot scores, but fold 2 always idle.",
    "code": "https://example.org/oracle",
    "inputs": {k: k == "symbolic_relations" for k in ("symbolic_relations", "boxes_3d", "poses", "rgb")}
    | {"external_pretrained": False},
    "parameters": 0,
    "seeds": [],
}


def _table(text: str, header: str) -> list[list[str]]:
    """The rows (cells stripped) of the markdown table whose header row starts with ``| header |``."""
    lines = text.split(f"| {header} |", 1)[1].splitlines()[2:]
    rows = []
    for line in lines:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _doc() -> str:
    return CLASSIFIER.read_text(encoding="utf-8")


def test_the_documented_node_columns_are_the_codes():
    rows = _table(_doc(), "column")
    classes = [r[1].split(" (")[0] for r in rows if r[0].isdigit()]
    assert classes == [*vocab.OBJECTS, *CONTEXT_NODES]
    assert [int(r[0]) for r in rows if r[0].isdigit()] == list(range(len(vocab.OBJECTS) + len(CONTEXT_NODES)))
    box = [r[1].split(":")[0].split(" ")[0] for r in rows if r[0].startswith("C +")]
    assert box[:6] == ["x0", "x1", "y0", "y1", "z0", "z1"] and len(box) == INSTANCE_BOX_FEATURES
    assert "box is columns 16-21 and the flag column 22" in _doc()


def test_the_documented_edge_columns_are_the_codes():
    rows = _table(_doc(), "column | relation")
    assert [r[1] for r in rows] == [*vocab.RELATIONS, "temporal"]
    assert rows[vocab.TEMPORAL][1] == "temporal"


def test_the_documented_layout_matches_an_observation(sim_mini):
    key = sim_mini.fold(1).test[0]
    env = BimanualActionsEnv(sim_mini, fold=1, split="test", include_boxes=True, window=3)
    env.reset(options={"recording": key})
    graphs = env.episode_graphs()
    for t in (0, 5):
        obs = graphs[t]
        assert obs.nodes.shape[1] == 16 + 7 and obs.edges.shape[1] == 16 and obs.edge_links.shape[1] == 2
        valid = obs.nodes[:, 22] == 1
        box = obs.nodes[valid, 16:22]
        assert valid.any() and (box[:, 0] <= box[:, 1]).all() and (box[:, 2] <= box[:, 3]).all()
        assert (box[:, 4] <= box[:, 5]).all()
        assert (obs.nodes[~valid, 16:23] == 0).all()
    assert graphs[0].edges[:, 15].sum() == 0  # the first frame has no past: no temporal edge
    assert graphs[5].edges[:, 15].sum() > 0
    ctx = BimanualActionsEnv(sim_mini, fold=1, split="test", context=("table",))
    obs, _ = ctx.reset(options={"recording": key})
    assert obs.nodes.shape[1] == 18 and obs.nodes[-1].argmax() == 16  # the table node, after the instances


def test_the_documented_agent_attributes_are_the_runners():
    from bimanual_bench.agents import AgentSettings

    attrs = {r[0].strip("`").split("(")[0] for r in _table(_doc(), "attribute")}
    assert attrs == {"act", "act_batch", "reset", *AgentSettings.__dataclass_fields__}
    defaults = {r[0].strip("`"): r[1].strip("`") for r in _table(_doc(), "attribute")}
    assert [defaults[k] for k in AgentSettings.__dataclass_fields__] == [
        repr(getattr(AgentSettings(), k)) for k in AgentSettings.__dataclass_fields__
    ]


def test_item8_one_wording_of_the_validation_take_with_the_split_sizes(sim_mini):
    wording = "of the five training subjects, take 7 of every task is the fold's validation"
    for path in (CLASSIFIER, REPO / "leaderboards" / "README.md"):
        text = " ".join(path.read_text(encoding="utf-8").split()).lower()
        assert wording in text, path
    rows = {r[0].strip("`"): [int(x) for x in r[1:]] for r in _table(_doc(), "dataset")}
    mini = SPECS["bimacs-sim-mini-v2"].sim
    per_subject = len(mini.tasks) * len(mini.takes)
    assert rows["bimacs-sim-mini-v2"] == [6 * per_subject, 5 * per_subject - 5 * 4, 5 * 4, per_subject]
    fold = sim_mini.fold(1)  # mini-v1 has mini-v2's recordings
    assert [len(sim_mini.keys), len(fold.train), len(fold.validation), len(fold.test)] == rows["bimacs-sim-mini-v2"]
    assert rows["bimacs-sim-v2"] == [540, 405, 45, 90]


def _docs_snippet() -> str:
    prose = _doc().split("## Train per fold and submit", 1)[1]
    return prose.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_per_fold_snippet_runs_to_a_verified_entry(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(_docs_snippet(), str(CLASSIFIER), "exec"), {"__name__": "docs"})
    out = tmp_path / "runs" / "bag-of-edges"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [*(f"fold_{f}.{e}" for f in FOLDS for e in ("json", "npz")), "submission.npz", "submission.meta.json"]
    )
    meta = json.loads((out / "submission.meta.json").read_text())
    assert set(meta["validation"]) == {str(f) for f in FOLDS}
    assert 0 < meta["validation"]["1"]["top1_macro_f1"] < 1 and meta["latency_ms_p95"] >= meta["latency_ms_median"]
    assert "bimanual-bench submit runs/bag-of-edges/submission.npz --meta" in capsys.readouterr().out
    entry = submit(out / "submission.npz", out / "submission.meta.json", leaderboard=tmp_path / "lb")
    assert entry.dataset_id == "bimacs-sim-mini-v2" and verify(tmp_path / "lb").ok


def test_check_meta_fails_before_any_training(sim_mini):
    from bimanual_bench.submission import check_meta, run_folds

    calls = []

    def train(dataset, fold):
        calls.append(fold)
        raise AssertionError("trained")

    bad = {**META, "code": "my notebook", "parameters": -1}
    bad.pop("seeds")
    with pytest.raises(MetadataError) as err:
        run_folds(train, sim_mini, meta=bad, progress=False)
    message = str(err.value)
    assert "missing metadata field(s) ['seeds']" in message and "'code'" in message and "'parameters'" in message
    assert calls == []
    assert check_meta(META, sim_mini) == META  # the fields the run fills in may be absent


def test_check_meta_command(tmp_path, capsys):
    path = tmp_path / "m.json"
    path.write_text(json.dumps({**META, "dataset": DATASET, "inputs": {}}))
    assert main(["leaderboard", "check-meta", str(path)]) == 1
    assert "field 'inputs' lacks" in capsys.readouterr().err
    path.write_text(json.dumps({**META, "dataset": DATASET}))
    assert main(["leaderboard", "check-meta", str(path)]) == 0
    out = capsys.readouterr().out
    assert "metadata fine for bimacs-sim-mini-v1 (filled in by the run: validation, latency_ms_median" in out
    assert "practice dataset (a subset of bimacs-sim-v1)" in out


def test_run_folds_saves_each_fold_and_resumes(sim_mini, tmp_path):
    from bimanual_bench.submission import run_folds

    class Idle:
        def act(self, obs, info):
            return np.eye(14, dtype=np.float32)[[0, 0]]

    trained = []

    def train(dataset, fold):
        trained.append(fold)
        if fold == 3 and len(trained) == 3:
            raise RuntimeError("crash in fold 3")
        return Idle()

    with pytest.raises(RuntimeError):
        run_folds(train, sim_mini, out=tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fold_1.json", "fold_1.npz", "fold_2.json", "fold_2.npz"]
    run = run_folds(train, sim_mini, out=tmp_path, progress=False)
    assert trained == [1, 2, 3, 3, 4, 5, 6]  # folds 1 and 2 were read back
    assert set(run.predictions) == {k for f in FOLDS for k in sim_mini.fold(f).test}
    assert len(run.latencies_ms) == sum(sim_mini[sim_mini.fold(f).test[0]].num_frames for f in FOLDS)


@pytest.fixture(scope="module")
def collapsed(sim_mini, tmp_path_factory):
    """An oracle on every fold but fold 2 (always idle), validation 0.84 everywhere, submitted to a new board."""
    preds = {}
    for f in FOLDS:
        for k in sim_mini.fold(f).test:
            labels = np.maximum(sim_mini.labels(k), 0).T  # [T, 2]
            preds[k] = np.eye(14, dtype=np.float32)[labels if f != 2 else np.zeros_like(labels)]
    meta = {**META, "validation": {str(f): {"top1_macro_f1": 0.84} for f in FOLDS}}
    meta |= {"latency_ms_median": 1.0, "latency_ms_p95": 2.0}
    tmp = tmp_path_factory.mktemp("collapsed")
    return make_submission(preds, meta, tmp / "sub.npz", dataset=sim_mini), tmp


def test_item5_submit_prints_every_fold_and_flags_a_collapsed_one(collapsed, capsys):
    gap = 0.15  # bimanual_bench.leaderboard.inspect.FOLD_GAP
    sub, tmp = collapsed
    lb = tmp / "lb5"
    assert main(["submit", str(sub.predictions), "--meta", str(sub.meta), "--leaderboard", str(lb)]) == 0
    out = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): line for line in out.splitlines() if re.match(r"\| fold \d", line)}
    assert list(rows) == [f"fold {f}" for f in FOLDS]
    assert "far below validation" in rows["fold 2"] and "far below" not in rows["fold 1"]
    assert "| 1.000 " in rows["fold 1"]
    assert f"warning: fold(s) [2] score {gap:g} or more below" in out


def test_item3_a_practice_board_is_announced_and_listed_apart(collapsed, capsys):
    sub, tmp = collapsed
    lb = tmp / "lb3"
    assert main(["submit", str(sub.predictions), "--meta", str(sub.meta), "--leaderboard", str(lb)]) == 0
    out = capsys.readouterr().out
    assert f"note: started a new board {lb / DATASET}/" in out
    assert "bimacs-sim-mini-v1 is a practice dataset (a subset of bimacs-sim-v1)" in out
    index = (lb / "README.md").read_text()
    main_table, practice = index.split("## Leaderboards", 1)[1].split("## Practice boards")
    assert DATASET not in main_table and "No entries yet." in main_table
    assert f"[`{DATASET}`]({DATASET}/README.md) (superseded by bimacs-sim-mini-v2) (practice: a subset of" in practice
    from bimanual_bench.leaderboard.official import practice_of

    assert practice_of("bimacs-sim-mini-v2") == "bimacs-sim-v2" and practice_of("bimacs-sim-v2") is None


def test_item9_datasets_list_and_show(collapsed, capsys):
    sub, tmp = collapsed
    lb = tmp / "lb9"
    submit(sub.predictions, sub.meta, leaderboard=lb, entry="oracle")
    assert main(["datasets"]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[2:] if line.strip()}
    assert "practice (subset of bimacs-sim-v2)" in rows["bimacs-sim-mini-v2"] and "official" in rows["bimacs-sim-v2"]
    assert set(SPECS) <= set(rows)
    assert main(["leaderboard", "list", "--leaderboard", str(lb)]) == 0
    out = capsys.readouterr().out
    assert "bimacs-sim-mini-v1 (1 entries) - practice board" in out and f"{DATASET}/oracle" in out
    assert main(["leaderboard", "show", "oracle", "--leaderboard", str(lb)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{DATASET}/oracle: Oracle") and "Per fold (first run):" in out and "fold 6" in out
    assert main(["leaderboard", "show", "nothing", "--leaderboard", str(lb)]) == 1
    assert f"no entry 'nothing' in {lb}; entries: {DATASET}/oracle" in capsys.readouterr().err


def test_rescore_rewrites_a_changed_score_and_lists_it(collapsed, capsys):
    sub, tmp = collapsed
    lb = tmp / "lbr"
    entry = submit(sub.predictions, sub.meta, leaderboard=lb, entry="oracle")
    path = entry.path / "scores.json"
    doc = json.loads(path.read_text())
    true = doc["top3_macro_f1"]
    doc["top3_macro_f1"] = 0.5
    path.write_text(json.dumps(doc, indent=2) + "\n")
    assert not verify(lb).ok
    assert main(["leaderboard", "rescore", "--dry-run", "--leaderboard", str(lb)]) == 0
    assert f"{DATASET}/oracle  top3_macro_f1: 0.5 -> {true!r}" in capsys.readouterr().out
    assert not verify(lb).ok  # a dry run writes nothing
    assert main(["leaderboard", "rescore", "--leaderboard", str(lb)]) == 0
    assert verify(lb).ok and json.loads(path.read_text())["top3_macro_f1"] == true
    assert main(["leaderboard", "rescore", "--leaderboard", str(lb)]) == 0
    assert "no stored number moved" in capsys.readouterr().out


def test_item6_scoring_one_fold_suggests_folds(sim_mini, tmp_path, capsys):
    class Idle:
        def act(self, obs, info):
            return np.eye(14, dtype=np.float32)[[0, 0]]

    path = evaluate(Idle(), sim_mini, folds=[1], progress=False).save(tmp_path / "fold1.npz")
    assert main(["score", str(path), "--dataset", DATASET]) == 1
    err = capsys.readouterr().err
    assert "the predictions cover fold(s) [1] only: score those (--folds 1, or folds=[1])" in err
    assert main(["score", str(path), "--dataset", DATASET, "--folds", "1", "--timeline", "subject_9/x"]) == 1
    assert "--timeline 'subject_9/x' is not a test recording of folds [1]" in capsys.readouterr().err
    key = sim_mini.fold(1).test[3]
    assert main(["score", str(path), "--dataset", DATASET, "--folds", "1", "--timeline", key]) == 0
    assert (tmp_path / "fold1_report" / "timeline.png").is_file()


def test_item7_the_license_is_an_spdx_string():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert project["project"]["license"] == "MIT"  # a table is deprecated: setuptools warned at every install
    assert "setuptools>=77" in project["build-system"]["requires"]


def test_item10_reproduce_help_counts_its_models_and_presets_are_indented(capsys):
    from baselines.cli import main as baselines_main
    from baselines.reproduce import MODELS

    with pytest.raises(SystemExit):
        baselines_main(["reproduce", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "four" not in text and f"TableII's{len(MODELS)},{','.join(MODELS)}" in text.replace(" ", "")
    assert baselines_main(["presets"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^  reference: \{\n {6}\"", out, re.M), out[:300]


def test_item10_early_stopping_says_why_it_stopped(capsys):
    import torch

    from baselines.early_stopping import EarlyStopping

    stop = EarlyStopping(torch.nn.Linear(1, 1), patience=2, max_iterations=3000, eval_every=10, progress=True)
    stop.start(1.0)
    for val in (0.9, 0.95, 0.97):
        for _ in range(10):
            stop.step(1.0, 4)
        stop.check(val)
    stop.finish()
    assert stop.reason == (
        "stopped early at iteration 30 of at most 3000: no new best validation loss in 2 checks (every 10 "
        "iterations); best 0.900 at iteration 10"
    )
    assert f"train: {stop.reason}" in capsys.readouterr().err


def test_item10_docs_say_what_the_code_does():
    text = " ".join((REPO / "baselines" / "README.md").read_text().split())
    assert "the environment has no context nodes" not in text and "environment's `context=` option" in text


def test_output_piped_into_head_ends_quietly(monkeypatch):
    """``bimanual-bench datasets | head -2`` printed a BrokenPipeError traceback (when head closed first)."""
    import argparse
    import io

    from bimanual_bench.cli import run_command

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")

    parser = argparse.ArgumentParser(prog="bimanual-bench")
    parser.set_defaults(func=closed)
    monkeypatch.setattr(sys, "stdout", io.StringIO())
    assert run_command(parser, []) == 0
