"""``score`` refuses a predictions ``.npz`` holding two members of one name (issue 26, item 6), as ``submit`` does:
``np.load`` keeps the last of them, so the file scored differently from what a reader of the first one sees."""

from __future__ import annotations

import io
import warnings
import zipfile

import numpy as np
import pytest
from test_score_cli import check_error, random_predictions, run

from bimanual_bench.evaluation import load_predictions
from bimanual_bench.scoring.report import PredictionsError


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def test_a_member_twice_is_refused_by_score(tiny, tmp_path, capsys):
    preds = random_predictions(tiny, tiny.keys)
    key = tiny.keys[0]
    path = tmp_path / "twice.npz"
    with warnings.catch_warnings(), zipfile.ZipFile(path, "w") as zf:
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name it writes
        for k, v in preds.items():
            zf.writestr(f"{k}.npy", _npy(v))
        zf.writestr(f"{key}.npy", _npy(np.zeros_like(preds[key])))  # the same recording again, other scores
    with pytest.raises(PredictionsError, match=rf"member '{key}.npy' appears more than once in the archive"):
        load_predictions(path)
    code, out, err = run(["score", str(path), "--dataset", "bimacs-sim-mini-v1"], capsys)
    check_error(code, out, err, str(path), f"member '{key}.npy' appears more than once")
    assert not (tmp_path / "twice_report").exists()
