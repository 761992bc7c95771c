"""``bimanual-bench score``: tables on stdout, report.json and figures on disk, one clear line for bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import reference_scoring as reference
from builders import tiny_dataset
from sklearn.metrics import f1_score

from bimanual_bench import vocab
from bimanual_bench.cli import main
from bimanual_bench.kit import default_metadata, write_recording
from bimanual_bench.predictions import save_predictions
from bimanual_bench.scoring import cli as score_cli
from bimanual_bench.scoring import score
from bimanual_bench.splits import SplitError, parse_folds

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def tiny(monkeypatch, tiny):
    """``--dataset tiny-test`` loads the tiny dataset (any other id goes to the real loader)."""
    real = score_cli.load_dataset

    def fake(name, *, root=None, progress=True):
        return tiny if name == "tiny-test" else real(name, root=root, progress=progress)

    monkeypatch.setattr(score_cli, "load_dataset", fake)
    return tiny


def random_predictions(tiny, keys, seed=0):
    """Scores right about half the time (every figure strictly between 0 and 1); ``dataset``: key -> Recording."""
    rng = np.random.default_rng(seed)
    out = {}
    for k in keys:
        labels = np.clip(tiny[k].labels.T, 0, None)  # [T, 2]
        scores = rng.random((len(labels), 2, 14)).astype(np.float32)
        right = rng.random(labels.shape) < 0.5
        scores[right, labels[right]] += 1.0
        out[k] = scores
    return out


def sklearn_macro_f1(tiny, predictions, keys):
    """Top-1 macro F1 with scikit-learn over the classes with support (all 14 when every class occurs)."""
    y_true, y_pred = [], []
    for k in keys:
        labels = tiny[k].labels.T.reshape(-1)
        pred = predictions[k].reshape(-1, 14).argmax(axis=1)
        keep = labels >= 0
        y_true.extend(labels[keep])
        y_pred.extend(pred[keep])
    return f1_score(y_true, y_pred, labels=sorted(set(y_true)), average="macro", zero_division=0)


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# --- a successful run ------------------------------------------------------------------------------------------------


def test_score_prints_tables_and_writes_report(tmp_path, tiny, capsys):
    preds = random_predictions(tiny, tiny.keys)
    path = save_predictions(tmp_path / "model_a.npz", preds)
    code, out, err = run(["score", str(path), "--dataset", "tiny-test"], capsys)
    assert code == 0, err
    expected = score(preds, tiny)
    macro = sklearn_macro_f1(tiny, preds, tiny.keys)
    assert expected.top1["macro"]["f1"] == pytest.approx(macro, abs=1e-12)
    assert 0.2 < macro < 0.8

    # the default folder beside the predictions, with the four files
    out_dir = tmp_path / "model_a_report"
    report = json.loads((out_dir / "report.json").read_text())
    assert report["dataset"] == "tiny-test" and report["folds"] == [1, 2, 3, 4, 5, 6]
    assert report["top1_macro_f1"] == pytest.approx(macro, abs=1e-12)
    assert report == json.loads(json.dumps(expected.to_dict()))
    for name in ("confusion_top1.png", "confusion_top3.png", "timeline.png"):
        data = (out_dir / name).read_bytes()
        assert data[:8] == PNG and len(data) > 5000, name

    # the printed numbers against the plain computation (reference_scoring), not against score() itself
    y_true, y_score = reference.labelled_pairs(tiny, preds, tiny.keys)
    ref1 = reference.framewise(y_true, reference.resolve(y_true, y_score, 1))
    ref3 = reference.framewise(y_true, reference.resolve(y_true, y_score, 3))
    assert ref1["macro"]["f1"] == pytest.approx(macro, abs=1e-12)

    # Table I: one row per action and the three averages, top-1 | top-3 columns
    lines = out.splitlines()
    for action in ("idle", "hold"):
        row = next(line for line in lines if line.startswith(f"| {action} "))
        cells = [c.strip() for c in row.strip("|").split("|")]
        i = vocab.ACTIONS.index(action)
        assert cells == [
            action,
            *(f"{ref1['per_class'][m][i]:.2f}" for m in ("precision", "recall", "f1")),
            *(f"{ref3['per_class'][m][i]:.2f}" for m in ("precision", "recall", "f1")),
        ]
    assert all(any(line.startswith(f"| {a} ") for line in lines) for a in vocab.ACTIONS)
    for avg in ("micro", "macro", "weighted"):
        row = next(line for line in lines if line.startswith(f"| {avg} avg"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[1:] == [f"{ref[avg][m]:.2f}" for ref in (ref1, ref3) for m in ("precision", "recall", "f1")]
    assert "macro averages over all 14 classes (every class has support)" in out

    # Table II row
    row = next(line for line in lines if line.startswith("| model_a"))
    mean, std, _ = reference.fold_mean_std(tiny, preds, range(1, 7), 1)
    assert (mean, std) == pytest.approx(expected.fold_mean_std("top1_macro_f1"), abs=1e-12)
    assert f"{macro:.2f}" in row and f"{ref3['macro']['f1']:.2f}" in row and f"{mean:.2f} ± {std:.2f}" in row

    # segmental table: both conventions, named
    segmental = reference.segmental(tiny, preds, tiny.keys)
    seq = segmental["per-sequence"]
    pooled = segmental["pooled"]
    seq_row = next(line for line in lines if "per-sequence (every class)" in line)
    pooled_row = next(line for line in lines if "pooled (idle excluded)" in line)
    assert [c.strip() for c in seq_row.strip("|").split("|")[1:]] == [
        f"{seq[k]:.3f}" for k in ("f1@10", "f1@25", "f1@50", "edit")
    ]
    assert [c.strip() for c in pooled_row.strip("|").split("|")[1:]] == [
        f"{pooled[k]:.3f}" for k in ("f1@10", "f1@25", "f1@50", "edit")
    ]

    # per fold, then mean ± std
    _, _, folds1 = reference.fold_mean_std(tiny, preds, range(1, 7), 1)
    mean3, std3, folds3 = reference.fold_mean_std(tiny, preds, range(1, 7), 3)
    for fold in range(1, 7):
        fold_row = next(line for line in lines if line.startswith(f"| fold {fold} "))
        cells = [c.strip() for c in fold_row.strip("|").split("|")]
        assert cells == [f"fold {fold}", "4", f"{folds1[fold - 1]:.3f}", f"{folds3[fold - 1]:.3f}"]
    assert f"macro F1 {mean:.3f} ± {std:.3f}, macro F1@3 {mean3:.3f} ± {std3:.3f}" in out
    assert str(out_dir) in out


def test_folds_and_out_options(tmp_path, tiny, capsys):
    keys = list(tiny.fold(1).test + tiny.fold(3).test)
    preds = random_predictions(tiny, keys, seed=1)
    path = save_predictions(tmp_path / "p.npz", preds)
    out_dir = tmp_path / "elsewhere" / "r"
    code, out, err = run(
        ["score", str(path), "--dataset", "tiny-test", "--folds", "1,3", "--out", str(out_dir)], capsys
    )
    assert code == 0, err
    report = json.loads((out_dir / "report.json").read_text())
    assert report["folds"] == [1, 3] and set(report["per_fold"]) == {"1", "3"}
    assert report["top1_macro_f1"] == pytest.approx(sklearn_macro_f1(tiny, preds, keys), abs=1e-12)
    assert not (tmp_path / "p_report").exists()
    assert "folds [1, 3]" in out


def test_score_a_kit_folder_end_to_end(tmp_path, capsys):
    """``--dataset bimacs-v1 --root DIR``: the real loader on a small KIT tree written by the KIT writer."""
    source = tiny_dataset(subjects=(1, 2), takes=(0, 7))
    root = tmp_path / "kit"
    written = []
    for i, rec in enumerate(source):
        t = rec.num_frames
        labels = np.stack([(np.arange(t) // 3 + i) % 14, (np.arange(t) // 2 + 2 * i) % 14]).astype(np.int16)
        labels[:, -1] = labels[:, -2]  # the key-frame format cannot end on a one-frame segment
        rec = dataclasses.replace(rec, labels=labels, metadata=default_metadata(t, 30))
        write_recording(root, rec)
        written.append(rec)
    test_keys = [r.key for r in written if r.key.startswith("subject_1/")]
    by_key = {r.key: r for r in written}
    preds = random_predictions(by_key, test_keys, seed=2)
    path = save_predictions(tmp_path / "kit_preds.npz", preds)
    code, out, err = run(["score", str(path), "--dataset", "bimacs-v1", "--root", str(root), "--folds", "1"], capsys)
    assert code == 0, err
    report = json.loads((tmp_path / "kit_preds_report" / "report.json").read_text())
    assert report["dataset"] == "bimacs-v1" and report["folds"] == [1]
    frames = sum(int((by_key[k].labels >= 0).sum()) for k in test_keys)
    assert report["top1"]["frames"] == frames
    assert report["top1_macro_f1"] == pytest.approx(sklearn_macro_f1(by_key, preds, test_keys), abs=1e-12)
    assert "bimacs-v1" in out


# --- bad input: one line on stderr, exit code 1 (a bad --folds: a usage error, exit code 2) ------------------------


def check_error(code, out, err, *fragments, exit_code=1):
    assert code == exit_code
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("bimanual-bench: error: ")
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_missing_predictions_file(tmp_path, tiny, capsys):
    missing = tmp_path / "nope.npz"
    check_error(*run(["score", str(missing), "--dataset", "tiny-test"], capsys), str(missing), "no such")


def test_unreadable_predictions_file(tmp_path, tiny, capsys):
    path = save_predictions(tmp_path / "p.npz", random_predictions(tiny, tiny.keys))
    path.write_bytes(path.read_bytes()[:100])
    check_error(*run(["score", str(path), "--dataset", "tiny-test"], capsys), str(path), "not a readable")
    text = tmp_path / "t.npz"
    text.write_text("not an archive")
    check_error(*run(["score", str(text), "--dataset", "tiny-test"], capsys), str(text), "not an .npz file")


def test_unknown_dataset_id(tmp_path, tiny, capsys):
    path = save_predictions(tmp_path / "p.npz", random_predictions(tiny, tiny.keys))
    check_error(*run(["score", str(path), "--dataset", "bimacs-v9"], capsys), "unknown dataset 'bimacs-v9'")


def test_real_dataset_without_root(tmp_path, tiny, capsys):
    path = save_predictions(tmp_path / "p.npz", random_predictions(tiny, tiny.keys))
    check_error(*run(["score", str(path), "--dataset", "bimacs-v1"], capsys), "pass root=")


def test_missing_recording(tmp_path, tiny, capsys):
    preds = random_predictions(tiny, tiny.keys)
    gone = tiny.fold(4).test[1]
    del preds[gone]
    path = save_predictions(tmp_path / "p.npz", preds)
    check_error(*run(["score", str(path), "--dataset", "tiny-test"], capsys), f"no predictions for recording {gone}")
    assert not (tmp_path / "p_report").exists()


def test_nan_scores(tmp_path, tiny, capsys):
    preds = random_predictions(tiny, tiny.keys)
    key = tiny.fold(2).test[0]
    preds[key][3, 1, 5] = np.nan
    path = save_predictions(tmp_path / "p.npz", preds)
    check_error(*run(["score", str(path), "--dataset", "tiny-test"], capsys), key, "NaN or infinite scores at frame 3")


def test_unknown_recording(tmp_path, tiny, capsys):
    preds = random_predictions(tiny, tiny.keys)
    preds["subject_1/task_3_k_pouring/take_0"] = preds[tiny.keys[0]]
    path = save_predictions(tmp_path / "p.npz", preds)
    check_error(*run(["score", str(path), "--dataset", "tiny-test"], capsys), "subject_1/task_3_k_pouring/take_0")


@pytest.mark.parametrize(
    ("folds", "fragment"),
    [
        ("7", "no fold 7"),
        ("0-3", "no fold 0"),
        ("a", "'a' is not a fold number"),
        ("1,,2", "'' is not a fold"),
        ("4-2", "'4-2' is not a fold number or a range"),
        ("1,1", "fold 1 is given twice"),
        ("1-3,2", "fold 2 is given twice"),
    ],
)
def test_bad_folds(tmp_path, tiny, capsys, folds, fragment):
    path = save_predictions(tmp_path / "p.npz", random_predictions(tiny, tiny.keys))
    argv = ["score", str(path), "--dataset", "tiny-test", "--folds", folds]
    check_error(*run(argv, capsys), "--folds", fragment, exit_code=2)


def test_unwritable_out(tmp_path, tiny, capsys):
    path = save_predictions(tmp_path / "p.npz", random_predictions(tiny, tiny.keys))
    blocker = tmp_path / "file"
    blocker.write_text("")
    check_error(*run(["score", str(path), "--dataset", "tiny-test", "--out", str(blocker)], capsys), str(blocker))


def test_parse_folds():
    assert parse_folds("1-6") == (1, 2, 3, 4, 5, 6)
    assert parse_folds("3,1") == (1, 3)
    assert parse_folds(" 2 ") == (2,)
    assert parse_folds("1-2,5") == (1, 2, 5)
    with pytest.raises(SplitError, match="no fold 9"):
        parse_folds("9")


def test_interrupt_is_exit_code_130(tmp_path, tiny, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(score_cli, "run_score", interrupted)
    path = save_predictions(tmp_path / "p.npz", random_predictions(tiny, tiny.keys))
    code, _, err = run(["score", str(path), "--dataset", "tiny-test"], capsys)
    assert code == 130 and err.strip() == "bimanual-bench: interrupted"
