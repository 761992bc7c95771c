"""Dataset cache locations that cannot be used (issue 26, item 13) are one clear error, not a traceback after minutes
of generating: ``$BIMANUAL_BENCH_CACHE`` a file, the cache file a folder, a folder that cannot be written."""

from __future__ import annotations

import numpy as np
import pytest

from bimanual_bench import data, load_dataset
from bimanual_bench.cache import CACHE_ENV, CacheError
from bimanual_bench.cli import main

MINI = "bimacs-sim-mini-v1"


@pytest.fixture
def fake_build(monkeypatch, sim_mini):
    """Generating hands back the session's mini dataset (no minutes); counts its calls."""
    calls = []

    def build(name, progress):
        calls.append(name)
        return list(sim_mini.recordings), data._expected(name)

    monkeypatch.setattr(data, "_build", build)
    return calls


def test_a_cache_variable_naming_a_file_is_refused_before_generating(tmp_path, monkeypatch, fake_build, capsys):
    a_file = tmp_path / "cache-file"
    a_file.write_text("x")
    monkeypatch.setenv(CACHE_ENV, str(a_file))
    with pytest.raises(CacheError, match=rf"{a_file}: not a folder; the dataset cache goes there \(set {CACHE_ENV}"):
        load_dataset(MINI, progress=False)
    assert fake_build == [] and a_file.read_text() == "x"
    predictions = tmp_path / "p.npz"
    np.savez(predictions, x=np.zeros(1))
    assert main(["score", str(predictions), "--dataset", MINI]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and f"{a_file}: not a folder" in err


def test_a_folder_in_the_cache_files_place_is_refused(tmp_path, monkeypatch, fake_build):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    (tmp_path / "cache" / f"{MINI}.npz").mkdir(parents=True)
    with pytest.raises(CacheError, match=rf"{MINI}.npz: a folder where the dataset cache file goes"):
        load_dataset(MINI, progress=False)
    assert fake_build == []


def test_a_cache_folder_that_cannot_be_written_is_a_clear_error(monkeypatch, fake_build):
    monkeypatch.setenv(CACHE_ENV, "/proc/self")  # a folder nobody (root included) creates files in
    with pytest.raises(CacheError, match=rf"/proc/self/{MINI}.npz: cannot write the dataset cache \(.*\); set "):
        load_dataset(MINI, progress=False)
