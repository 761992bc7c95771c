"""The sub-commands of ``bimanual-bench-baselines``, one module per capability (see :mod:`baselines.cli`).

Each module has an ``add_parser(subparsers)`` that adds its sub-commands and sets ``func`` on each; this package
holds the options and steps they share.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from bimanual_bench.errors import UsageError
from bimanual_bench.registry import DEFAULT_DATASET

DEVICES: tuple[str, ...] = ("cpu", "cuda")
"""The values of ``--device``."""


def add_common(parser: argparse.ArgumentParser, *, dataset: bool = True) -> None:
    """``--dataset``/``--root`` (unless ``dataset=False``), ``--threads`` and ``--no-progress``."""
    if dataset:
        parser.add_argument("--dataset", default=DEFAULT_DATASET, help=f"dataset id (default: {DEFAULT_DATASET})")
        parser.add_argument("--root", default=None, help="KIT folder (only for the real dataset bimacs-v1)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def set_threads(n: int | None) -> None:
    """torch's CPU thread count, when ``--threads`` is given."""
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise UsageError(f"--threads must be a positive number of threads, got {n}")
        import torch

        torch.set_num_threads(n)


def check_out_file(path: str | None, option: str = "--out") -> None:
    """Refuse, before any work, an output file ``path`` that cannot be written: a folder, or a parent that is a file
    (``predict --out`` an existing folder failed only after predicting)."""
    if path is None:
        return
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{option} {out}: a folder; expected the path of the file to write")
    for parent in out.parents:
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise UsageError(f"{option} {out}: {parent} is not a folder")
            break


def comma_list(text: str) -> list[str]:
    """``"a, b,,c"`` -> ``["a", "b", "c"]``: the names of a comma-separated option (``--models``, ``--cells``)."""
    return [item.strip() for item in text.split(",") if item.strip()]


def load(name: str, root: str | None):
    """The dataset of ``--dataset`` (and ``--root``)."""
    import bimanual_bench

    return bimanual_bench.load_dataset(name, root=root)


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_overrides(items) -> dict:
    """``--set FIELD=VALUE`` options as a dict (values read as JSON where they parse, else as text)."""
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--set expects FIELD=VALUE, got {item!r}")
        out[key.strip()] = _value(value)
    return out
