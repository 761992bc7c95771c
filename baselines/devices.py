"""The torch device a run uses: :func:`pick_device`, for ``reproduce`` and the local executor alike.

Its own module so that :mod:`baselines.executors` and :mod:`baselines.reproduce` (which uses the executors) both
import it without importing each other.
"""

from __future__ import annotations

import torch

from bimanual_bench.errors import BimanualBenchError

DEVICES: tuple[str, ...] = ("cpu", "cuda")
"""The devices a run may ask for."""


class DeviceError(BimanualBenchError, ValueError):
    """An unknown device, or CUDA asked for where torch sees none."""


def pick_device(device: str | None) -> str:
    """``device`` checked against this machine's torch; ``None`` picks CUDA when torch sees it, else the CPU."""
    if device is None:
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in DEVICES:
        raise DeviceError(f"unknown device {device!r}; expected cpu or cuda")
    if device == "cuda" and not torch.cuda.is_available():
        raise DeviceError("--device cuda, but torch sees no CUDA device")
    return device
