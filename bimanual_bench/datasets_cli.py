"""``bimanual-bench datasets``: every dataset id, what it is, and its leaderboard (official, practice or none)."""

from __future__ import annotations

import argparse

from .registry import SPECS, DatasetSpec


def board_of(spec: DatasetSpec) -> str:
    """``official``, ``practice (subset of ID)`` or ``none``."""
    from .leaderboard.official import practice_of

    if not spec.leaderboard:
        return "none"
    full = practice_of(spec.id)
    return f"practice (subset of {full})" if full else "official"


def datasets_text() -> str:
    """The table ``bimanual-bench datasets`` prints."""
    from tabulate import tabulate

    rows = []
    for spec in SPECS.values():
        sim = spec.sim
        size = len(sim.subjects) * len(sim.tasks) * len(sim.takes) if sim else 540
        note = f"superseded by {spec.superseded_by}" if spec.superseded_by else ""
        rows.append([spec.id, spec.kind, size, board_of(spec), note or "-", spec.env_id or "-"])
    headers = ["id", "kind", "recordings", "leaderboard", "status", "gymnasium id"]
    return (
        tabulate(rows, headers=headers)
        + "\n\nkind sim: generated on first use; kit: read from a KIT folder (--root). Descriptions: "
        "bimanual-bench sim list, docs/simulator.md, docs/real-dataset.md."
    )


def _datasets(args: argparse.Namespace) -> int:
    print(datasets_text())
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``datasets`` to the main command line."""
    p = subparsers.add_parser("datasets", help="list the dataset ids and their leaderboards")
    p.set_defaults(func=_datasets)
    return p


__all__ = ["add_parser", "board_of", "datasets_text"]
