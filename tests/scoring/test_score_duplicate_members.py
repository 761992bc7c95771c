"""``score`` reads predictions with ``submit``'s reader (issue 26, items 5, 6 and 15): a predictions ``.npz``
holding two members of one name is refused (``np.load`` kept the last of them), a member declaring a huge array is
refused before it is inflated, and the compact format the leaderboard stores is scored."""

from __future__ import annotations

import io
import warnings
import zipfile

import numpy as np
import pytest
from builders import submission_meta
from test_score_cli import check_error, random_predictions, run

from bimanual_bench.predictions import load_predictions
from bimanual_bench.scoring.report import PredictionsError


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def test_a_member_twice_is_refused_by_score(tiny, sim_mini, tmp_path, capsys):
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


def test_score_reads_the_compact_format_the_leaderboard_stores(sim_mini, tmp_path, capsys):
    """Issue 26, item 15: ``score`` refused a stored entry's ``predictions.npz`` (compact top-3 ids)."""
    from bimanual_bench.leaderboard import make_submission
    from bimanual_bench.scoring import score

    rng = np.random.default_rng(1)
    preds = {k: rng.random((sim_mini[k].num_frames, 2, 14), dtype=np.float32) for k in sim_mini.keys}
    meta = submission_meta(
        "Random", "Random scores.", "https://example.org/random", latency_ms_median=1.0, latency_ms_p95=2.0
    )
    sub = make_submission(preds, meta, tmp_path / "compact.npz", dataset=sim_mini)
    code, out, err = run(["score", str(sub.predictions), "--dataset", "bimacs-sim-mini-v1"], capsys)
    assert code == 0, err
    expected = score(preds, sim_mini).summary()["top1_macro_f1"]  # top-3 ids keep the top-1 choice
    assert f"{expected:.3f}" in out


def test_score_refuses_a_compression_bomb_before_inflating_it(sim_mini, tmp_path, capsys):
    """Issue 26, item 5: ``score`` inflated a small file's members whole (1.11 GB from 0.97 MB); ``submit`` checked
    each member's header first. Here one member declares 224 MB of zeros in about 0.2 MB."""
    import tracemalloc

    key = sim_mini.keys[0]
    frames = 2_000_000
    path = tmp_path / "bomb.npz"
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False, "shape": (frames, 2, 14)})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf, zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
        fh.write(header.getvalue())
        block = bytes(4 * 2 * 14 * 10_000)
        for _ in range(frames // 10_000):
            fh.write(block)
    assert path.stat().st_size < 2_000_000
    tracemalloc.start()
    try:
        code, out, err = run(["score", str(path), "--dataset", "bimacs-sim-mini-v1"], capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    check_error(code, out, err, str(path), key)
    assert peak < 50_000_000, f"{peak / 1e6:.0f} MB"
