"""Checks ``reproduce`` shares with other modules: the device (:mod:`baselines.devices`, also the local executor's)
and the dataset a remote worker loads by id (read from the registry; a KIT dataset brings its own root)."""

from __future__ import annotations

import pytest
import torch
from builders import tiny_dataset

from baselines import devices, executors, reproduce
from bimanual_bench.data import Dataset


class Stop(Exception):
    pass


class RecordingExecutor(executors.Executor):
    """A remote executor that records the first task it is given and stops the run there."""

    name = "recording"
    remote = True

    def resolve_device(self, device):
        return "cpu"

    def run(self, tasks, log=print):
        self.kwargs = tasks[0].kwargs
        raise Stop
        yield  # a generator, as executors are


def test_pick_device_is_shared():
    assert reproduce.pick_device is devices.pick_device
    assert executors.LocalExecutor().resolve_device("cpu") == "cpu"
    assert devices.pick_device(None) == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(devices.DeviceError, match="unknown device 'tpu'; expected cpu or cuda"):
        executors.LocalExecutor().resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(devices.DeviceError, match="torch sees no CUDA device"):
            devices.pick_device("cuda")


def test_a_remote_run_loads_a_kit_dataset_from_its_own_root(tmp_path):
    tiny = tiny_dataset()
    real = Dataset("bimacs-v1", tiny.recordings, tiny.content_hash, root=tmp_path / "kit")
    executor = RecordingExecutor()
    with pytest.raises(Stop):
        reproduce.reproduce(real, out=tmp_path / "run", models="contact", folds="1", executor=executor, log=str)
    assert executor.kwargs["dataset_id"] == "bimacs-v1" and executor.kwargs["root"] == str(tmp_path / "kit")
    bare = Dataset("bimacs-v1", tiny.recordings, tiny.content_hash)  # no root known: refused before anything runs
    with pytest.raises(reproduce.ReproduceError, match="pass root=<KIT folder>"):
        reproduce.reproduce(bare, out=tmp_path / "bare", models="contact", folds="1", executor=RecordingExecutor())
    assert not (tmp_path / "bare").exists()
    sim = Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash)  # a simulated id needs no root
    executor = RecordingExecutor()
    with pytest.raises(Stop):
        reproduce.reproduce(sim, out=tmp_path / "sim", models="contact", folds="1", executor=executor, log=str)
    assert executor.kwargs["root"] is None
