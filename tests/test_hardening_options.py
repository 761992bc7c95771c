"""Option values that made no sense were accepted or crashed (issue 26, items 9 and 14): ``--threads 0``,
``--set learning_rate=-1`` or ``nan`` (after ``run.json`` was written), ``kit inspect --fps nan``/``inf``/``1e-300``,
``window=2**63``. Each is one line naming the option and what was expected, exit code 2, and nothing written."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.cli import main as baselines_main
from baselines.experiment import ConfigError
from baselines.registry import experiment
from bimanual_bench.cli import main
from bimanual_bench.env import check_window

MAX_WINDOW = 3000  # bimanual_bench.env.MAX_WINDOW (a literal: the test also runs on the code before it)


def _one_line(err: str, *fragments: str) -> None:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for f in fragments:
        assert f in err, err


@pytest.mark.parametrize("threads", ["0", "-3"])
def test_threads_must_be_positive(threads, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["reproduce", "--dataset", "bimacs-sim-mini-v1", "--folds", "1", "--out", str(out), "--threads", threads]
    assert baselines_main(argv) == 2
    _one_line(capsys.readouterr().err, f"--threads must be a positive number of threads, got {threads}")
    assert not out.exists()


@pytest.mark.parametrize(
    "setting, message",
    [
        ("learning_rate=-1", "field 'learning_rate' must be a finite positive number, got -1"),
        ("learning_rate=NaN", "field 'learning_rate' must be a finite positive number, got nan"),
        ("learning_rate=fast", "field 'learning_rate' must be a finite positive number, got 'fast'"),
        ("latent_size=abc", "field 'latent_size' must be a positive integer, got 'abc'"),
        ("max_iterations=1.5", "field 'max_iterations' must be a positive integer, got 1.5"),
        ("val_samples=0", "field 'val_samples' must be a positive integer, got 0"),
    ],
)
def test_a_bad_override_is_refused_before_the_run_folder_is_written(setting, message, sim_mini, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["reproduce", "--dataset", "bimacs-sim-mini-v1", "--folds", "1", "--models", "no-temporal"]
    code = baselines_main([*argv, "--out", str(out), "--device", "cpu", "--no-progress", "--set", setting])
    assert code in (1, 2)
    _one_line(capsys.readouterr().err, message)
    assert not out.exists()  # no run.json that would refuse the corrected run


def test_the_paper_and_quick_configurations_pass_the_checks():
    for preset in ("paper", "quick"):
        assert experiment("reference", preset).train.learning_rate > 0
    with pytest.raises(ConfigError, match="'patience' must be a positive integer, got True"):
        experiment("reference", "quick", patience=True)


@pytest.mark.parametrize("fps", ["nan", "inf", "1e-300", "-5", "0"])
def test_kit_inspect_fps_must_be_a_frame_rate(fps, tmp_path, capsys):
    assert main(["kit", "inspect", "--root", str(tmp_path), "--fps", fps]) == 2
    _one_line(capsys.readouterr().err, "--fps must be a frame rate of 1 to 1000 frames per second")


@pytest.mark.parametrize("window", [2**63, MAX_WINDOW + 1])
def test_a_window_is_bounded(window):
    with pytest.raises(ValueError, match=rf"window must be at most {MAX_WINDOW} frames, got {window}"):
        check_window(window)
    assert check_window(MAX_WINDOW) == MAX_WINDOW


def test_include_boxes_must_be_a_bool(tiny):
    """Issue 26, item 9: ``include_boxes='no'`` is truthy and turned the boxes on."""
    from bimanual_bench.env import BimanualActionsEnv

    with pytest.raises(TypeError, match="include_boxes must be True or False, got 'no'"):
        BimanualActionsEnv(tiny, fold=1, include_boxes="no")
    assert BimanualActionsEnv(tiny, fold=1, include_boxes=np.bool_(False)).include_boxes is False


@pytest.mark.parametrize(
    "action, dtype",
    [
        (np.full((2, 14), 1 + 2j), "complex128"),
        (np.full((2, 14), "1.0"), "<U3"),
        ([["1"] * 14] * 2, "<U1"),
    ],
)
def test_step_refuses_complex_or_text_actions(action, dtype, tiny):
    """Issue 26, item 9: the imaginary part was dropped and text parsed as numbers."""
    from bimanual_bench.env import BimanualActionsEnv

    env = BimanualActionsEnv(tiny, fold=1)
    env.reset()
    with pytest.raises(ValueError, match=rf"frame 0: the action must be real-valued scores, got dtype {dtype}"):
        env.step(action)
    env.step(np.zeros((2, 14), np.float32))  # a real action still goes
