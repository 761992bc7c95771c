"""``bimanual-bench-baselines``: the paper's tables in one command, and the template baseline.

Subcommands:

- ``reproduce``: train every model (reference and ablations) on every fold, predict, score, write the tables,
  figures and predictions (see :mod:`baselines.reproduce`). The README's main command::

      bimanual-bench-baselines reproduce --dataset bimacs-sim-v2 --preset quick --out runs/quick

  ``--executor ray [--address auto] [--cpus-per-task C] [--gpus-per-task G]`` runs each pair as a Ray task
  (:mod:`baselines.executors`); it exits 1, naming the failed pairs, if some failed after a retry.

- ``predict``: a saved checkpoint's predictions for its fold's test subject (checked against the dataset hash).
- ``template``, ``logistic``: train and evaluate :mod:`baselines.template` or :mod:`baselines.logistic` (one model
  per fold) through the evaluation runner.
- ``submit``: a reproduce run's models and the template as leaderboard entries (see :mod:`baselines.submission`).
- ``study``: the processing-steps × latent-size study (see :mod:`baselines.study`).
- ``presets``: list the models and presets with their full configurations.
- ``bench-inference``: online-inference latency (fast, bfloat16, straightforward) and the bfloat16 agreement
  (see :mod:`baselines.bench_inference`).

Each module of :data:`COMMANDS` registers its sub-commands (``add_parser(subparsers)``), as in
:mod:`bimanual_bench.cli`, whose :func:`~bimanual_bench.cli.run_command` runs them with the same exit codes: 0 done;
1 the work failed (an error while running: a checkpoint or run folder that does not match, failed pairs, bad data),
one line on stderr; 2 usage (argparse's own errors, e.g. a ``--preset`` or ``--device`` outside its choices, and
option values refused before any work starts: ``--models``, ``--folds``, ``--set``, the executor's options), one line
for the latter; 130 interrupted (re-running the same command resumes).
"""

from __future__ import annotations

import os

# Idle OpenMP threads sleep instead of spinning (read when torch loads, so before any import of it): with numpy
# batch building between torch calls, spinning workers starve the main thread (measured on a busy 2-core machine:
# 2 threads ran 10x slower than 1 without this, as fast with it).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import importlib  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from bimanual_bench.cli import run_command  # noqa: E402

COMMANDS: tuple[str, ...] = (
    "baselines.commands.reproduce",
    "baselines.commands.frame_baselines",
    "baselines.commands.submit",
    "baselines.commands.study",
    "baselines.commands.robustness",
    "baselines.bench_inference",
)
"""Modules that contribute sub-commands."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bimanual-bench-baselines", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        importlib.import_module(module).add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    return run_command(build_parser(), argv, interrupted="interrupted; re-run the same command to resume")


if __name__ == "__main__":
    raise SystemExit(main())
