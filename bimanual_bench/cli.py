"""The ``bimanual-bench`` command line: one entry point, one sub-command per capability.

Each capability registers its own sub-command in :data:`COMMANDS` (a module path with an ``add_parser(subparsers)``
function that sets ``func`` on its parser), so this file stays small and imports only what a command needs.

Exit codes (the same for ``bimanual-bench-baselines``, which runs its commands through :func:`run_command`):

- ``0``: done;
- ``1``: the work failed: an error while running (bad or missing data, files, ids or entries; a refused
  submission; a failed download or pair; a verification that found problems), printed as one line
  ``bimanual-bench: error: ...``;
- ``2``: usage: the command line cannot run as given: argparse's own errors (an unknown option, a value outside
  ``choices``, a missing argument: usage and message from argparse), a command without its sub-command (its help),
  and :class:`~bimanual_bench.errors.UsageError` for option values the parser cannot check (a ``--folds`` list),
  printed as one line;
- ``130``: interrupted (Ctrl-C).

Output piped into a reader that closes early (``bimanual-bench datasets | head``) ends the command quietly (exit 0).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from . import __version__
from .errors import BimanualBenchError, UsageError

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

COMMANDS: tuple[str, ...] = (
    "bimanual_bench.kit.cli",
    "bimanual_bench.kit.download_cli",
    "bimanual_bench.prepare_cli",
    "bimanual_bench.sim.cli",
    "bimanual_bench.scoring.cli",
    "bimanual_bench.scoring.robustness_cli",
    "bimanual_bench.perception.cli",
    "bimanual_bench.leaderboard.cli",
    "bimanual_bench.datasets_cli",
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


def run_command(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None = None, *, interrupted: str = "interrupted"
) -> int:
    """Parse ``argv``, run the chosen command's ``func(args)`` and map its outcome to the exit codes above."""
    args = parser.parse_args(argv)  # argparse's own usage errors exit with 2 here
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or EXIT_OK)
    except UsageError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BimanualBenchError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"{parser.prog}: {interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (``| head``): stop quietly, as a Unix tool does
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - Python flushes stdout at exit; this one cannot fail
        except OSError:
            pass
        return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    return run_command(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
