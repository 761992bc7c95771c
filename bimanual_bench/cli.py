"""The ``bimanual-bench`` command line: one entry point, one sub-command per capability.

Each capability registers its own sub-command in :data:`COMMANDS` (a module path with an ``add_parser(subparsers)``
function that sets ``func`` on its parser), so this file stays small and imports only what a command needs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import BimanualBenchError

COMMANDS: tuple[str, ...] = (
    "bimanual_bench.kit.cli",
    "bimanual_bench.kit.download_cli",
    "bimanual_bench.prepare_cli",
    "bimanual_bench.sim.cli",
    "bimanual_bench.scoring.cli",
    "bimanual_bench.perception.cli",
    "bimanual_bench.leaderboard.cli",
)
"""Modules that contribute sub-commands."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bimanual-bench",
        description="Benchmark for bimanual action recognition from scene graphs (KIT Bimanual Actions).",
    )
    parser.add_argument("--version", action="version", version=f"bimanual-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        importlib.import_module(module).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except BimanualBenchError as exc:
        print(f"bimanual-bench: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
