"""Mutation testing of the modules that decide scores and guard data (``make mutate``; docs/setup.md).

    python tools/mutate.py run [--resume] [--max-children 2] [PATTERN ...]   mutmut over MODULES, then the table
    python tools/mutate.py table [--out FILE]                                  the table of the last run

``run`` is ``mutmut run`` (the rest of the configuration is ``[tool.mutmut]`` in pyproject.toml) with these changes:
the files mutated and each one's tests come from :data:`MODULES` (a mutant runs only the tests of its module's own
files that call the mutated function, none marked slow and none over :data:`MAX_TEST_SECONDS`); the fork server
freezes its heap and preloads the mini dataset; a mutant's tests run fastest first; the modules run in
:data:`MODULES`' order. Without ``--resume`` or patterns it starts afresh (``rm -rf mutants``), so the table is one
whole run's.

``table`` counts each module's mutants by mutmut's verdict and writes a Markdown table: the kill rate is
killed / (mutants − equivalent), where a mutant counts as equivalent only where :data:`SURVIVORS` (the file
``tools/mutate_survivors.toml``) says so and why; every survivor is listed with its recorded reason, and one that
has none is listed as such. ``python tools/readme_tables.py --block mutation=FILE`` puts the table into
docs/setup.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import time
from collections import Counter
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: mutmut brings toml
    import toml as tomllib

REPO = Path(__file__).resolve().parent.parent
MUTANTS = REPO / "mutants"
SURVIVORS = REPO / "tools" / "mutate_survivors.toml"

MODULES: dict[str, tuple[str, ...]] = {
    "bimanual_bench/scoring/*": ("tests/scoring/", "tests/robustness/test_robustness_scoring.py"),
    "bimanual_bench/predictions.py": (
        "tests/leaderboard/test_leaderboard_predictions.py",
        "tests/leaderboard/test_leaderboard_hardening.py",
    ),
    "bimanual_bench/leaderboard/entries.py": (
        "tests/leaderboard/test_leaderboard_submit.py",
        "tests/leaderboard/test_leaderboard_verify.py",
        "tests/leaderboard/test_leaderboard_hardening.py",
        "tests/leaderboard/test_leaderboard_hardening_two.py",
        "tests/leaderboard/test_leaderboard_seeds.py",
        "tests/leaderboard/test_leaderboard_robustness.py",
    ),
    "bimanual_bench/jsonread.py": ("tests/test_hardening_regular_files.py",),
    "bimanual_bench/atomic.py": (
        "tests/data/test_atomic.py",
        "tests/data/test_atomic_folders.py",
        "tests/data/test_cache.py",
    ),
    "bimanual_bench/splits.py": ("tests/data/test_splits.py",),
    "bimanual_bench/registry.py": ("tests/data/test_registry.py", "tests/data/test_data.py"),
    "bimanual_bench/env.py": ("tests/env/",),
    "bimanual_bench/samples.py": ("tests/adapters/test_torch_dataset.py", "tests/env/"),
    "bimanual_bench/graphs/*": ("tests/graphs/",),
    "baselines/early_stopping.py": ("tests/baselines/test_baselines_early_stopping.py",),
}
"""The one list to edit when a module moves: each mutated source file (or ``folder/*``, relative to the repository)
and its own test files, the only tests its mutants run against, most important first (a run tests the modules in
this order, so one stopped early has done the scorer and the guards). mutmut's ``only_mutate`` and its test
selection are made from it (:func:`configure`), so pyproject.toml's ``[tool.mutmut]`` does not repeat it."""

PYTEST_ARGS = [
    *("-m", "not slow", "-o", "addopts=", "-p", "no:benchmark", "-p", "no:cacheprovider"),
    "--deselect",
    "tests/leaderboard/test_leaderboard_hardening.py::test_a_record_that_is_not_a_regular_file_is_refused_without_reading_it",
]
"""Added to every pytest run of mutmut's: tests marked ``slow`` never run against mutants (nor in the stats run); the
project's ``addopts`` (``-ra --benchmark-disable``) and the benchmark and cache plugins only cost each mutant's
pytest start-up time. The test deselected reads ``meta.json`` (``leaderboard/meta.py``, not mutated) in a subprocess
with a 20-s limit, which a subprocess importing the mutated package on the loaded machine overran (the stats run
stops at a failing test); mutmut could not select it anyway, as it runs nothing in-process."""

MAX_TEST_SECONDS = 2.0
"""A test that took longer than this in the stats run is not run against mutants (:func:`restrict`): a surviving
mutant runs all its tests, so one 15-s test among a module's hundreds of mutants costs more than the rest together.
The tests left out are recorded in ``mutants/run.json`` and named in the table."""

KILLED = {1, 3}  # a failing test; pytest's internal error
TIMEOUT = {36, -24, 24, 152, 255}
NO_TESTS = {5, 33}


def module_name(source: str) -> str:
    """The dotted module (or package) name of a :data:`MODULES` key: ``bimanual_bench/scoring/*`` →
    ``bimanual_bench.scoring``, ``bimanual_bench/splits.py`` → ``bimanual_bench.splits``."""
    path = source.removesuffix("/*").removesuffix(".py")
    return path.replace("/", ".")


def module_of(name: str) -> str:
    """The :data:`MODULES` key of a mutant or mangled function name (``pkg.mod.x_func__mutmut_3``)."""
    dotted = name.partition("__mutmut_")[0].rpartition(".")[0]
    for key in sorted(MODULES, key=lambda k: len(module_name(k)), reverse=True):
        mod = module_name(key)
        if dotted == mod or dotted.startswith(mod + "."):
            return key
    raise KeyError(f"{name}: in none of the mutated modules {sorted(MODULES)}")


def test_paths() -> list[str]:
    """Every test path of :data:`MODULES`, once each, in order: the stats run's selection."""
    return list(dict.fromkeys(path for paths in MODULES.values() for path in paths))


def restrict(
    tests_by_function: dict[str, set[str]],
    duration_by_test: dict[str, float],
    max_seconds: float = MAX_TEST_SECONDS,
) -> list[str]:
    """Keep, for each function, only the tests under its module's test paths that took at most ``max_seconds``
    in the stats run (in place); returns the tests left out for their time."""
    slow = sorted(t for t, seconds in duration_by_test.items() if seconds > max_seconds)
    for name, tests in tests_by_function.items():
        paths = MODULES[module_of(name)]
        tests_by_function[name] = {t for t in tests if t.startswith(paths) and t not in slow}
    return slow


def configure() -> None:
    """mutmut's configuration from pyproject.toml, with ``only_mutate``, the test selection and the pytest
    arguments from :data:`MODULES` and :data:`PYTEST_ARGS`."""
    import dataclasses

    from mutmut import configuration

    loaded = configuration.config()
    configuration._config = dataclasses.replace(
        loaded,
        only_mutate=list(MODULES),
        pytest_add_cli_args_test_selection=test_paths(),
        pytest_add_cli_args=[*loaded.pytest_add_cli_args, *PYTEST_ARGS],
    )


def run(resume: bool, max_children: int, patterns: list[str] | None = None) -> int:
    """``mutmut run`` with :func:`restrict` applied to its test selection; ``patterns``: only the mutants whose
    names match (``bimanual_bench.splits.*``), run again even where they have a result.

    Two changes to how mutmut runs a mutant make each one cost about 0.4 s of pytest start-up instead of 1.5 s on
    the loaded project machine: the fork server freezes its heap after warming up (``gc.freeze``), so the
    ``gc.collect`` pytest makes at the end of each session does not walk torch's and the collected tests' objects
    in every mutant's process; and a mutant's tests run fastest first (mutmut's fork server runs them in set
    order), so a killed mutant stops (``-x``) after the cheapest failing test."""
    import gc

    import mutmut.__main__ as mm
    from mutmut.runners.harness import PytestRunner
    from mutmut.state import state

    if not resume and MUTANTS.exists():
        shutil.rmtree(MUTANTS)
    os.chdir(REPO)  # mutmut reads pyproject.toml and writes mutants/ in the working directory
    configure()
    left_out: list[str] = []
    original = mm.collect_or_load_stats

    def collect_then_restrict(*args, **kwargs):
        original(*args, **kwargs)
        left_out[:] = restrict(state().tests_by_mangled_function_name, state().duration_by_test)

    mm.collect_or_load_stats = collect_then_restrict

    # A fresh stats run has just run every selected test on the unmutated code and stops the run if one fails
    # (mutmut's run_stats_collection), so mutmut's "clean tests" run after it would only repeat it.
    stats_ran = []
    original_stats = mm.run_stats_collection

    def stats_then_note(*args, **kwargs):
        original_stats(*args, **kwargs)
        stats_ran.append(kwargs.get("tests", args[1] if len(args) > 1 else None) is None)

    original_runner = mm.get_mutant_runner

    cpu_at_start: list[float] = []

    def runner_without_repeat(*args, **kwargs):
        runner = original_runner(*args, **kwargs)
        clean = runner.run_clean_tests
        runner.run_clean_tests = lambda tests: 0 if stats_ran and all(stats_ran) else clean(tests)
        startup = runner.startup

        def startup_noting_the_time():  # the mutants' CPU time is what the processes use from here on
            cpu_at_start[:] = [cpu_seconds(), time.monotonic()]
            startup()

        runner.startup = startup_noting_the_time
        return runner

    original_warm_up = PytestRunner.warm_up
    original_run_tests = PytestRunner.run_tests

    def warm_up_then_freeze(self):
        original_warm_up(self)
        preload_session_fixtures()
        gc.collect()
        gc.freeze()

    def run_fastest_first(self, *, mutant_name, tests):
        durations = state().duration_by_test
        return original_run_tests(self, mutant_name=mutant_name, tests=sorted(tests, key=lambda t: durations.get(t, 0)))

    # mutmut runs the mutants in order of their tests' total time; run them module by module in MODULES' order.
    original_estimate = mm.estimated_worst_case_time
    rank = {key: i for i, key in enumerate(MODULES)}
    mm.estimated_worst_case_time = lambda name: (rank[module_of(name)], original_estimate(name))

    mm.run_stats_collection = stats_then_note
    mm.get_mutant_runner = runner_without_repeat
    PytestRunner.warm_up = warm_up_then_freeze
    PytestRunner.run_tests = run_fastest_first
    # The mutants this part runs (for its rate): a pattern's matches, or on --resume those without a result.
    import fnmatch

    before = verdicts() if MUTANTS.exists() else {}
    todo = (
        {n for n in before if any(fnmatch.fnmatch(n, pat) for pat in patterns)}
        if patterns
        else ({n for n, code in before.items() if code is None} if resume else None)
    )
    start = time.monotonic()
    mm.cli(["run", "--max-children", str(max_children), *(patterns or [])], standalone_mode=False)
    seconds = round(time.monotonic() - start)
    ran = [
        n for n, code in verdicts().items() if code is not None and code not in NO_TESTS and (todo is None or n in todo)
    ]
    mutants_cpu = round(cpu_seconds() - cpu_at_start[0]) if cpu_at_start else None
    mutants_wall = round(time.monotonic() - cpu_at_start[1]) if cpu_at_start else None
    info = MUTANTS / "run.json"
    earlier = json.loads(info.read_text()).get("parts", []) if resume and info.exists() else []
    info.write_text(
        json.dumps(
            {
                "seconds": seconds,
                "parts": [
                    *earlier,
                    {
                        "seconds": seconds,
                        "patterns": patterns or [],
                        "load": os.getloadavg()[0],
                        "mutants_seconds": mutants_wall,
                        "mutants_cpu_seconds": mutants_cpu,
                        "mutants_run": len(ran),
                    },
                ],
                "max_children": max_children,
                "cpu": cpu_name(),
                "resumed": resume,
                "patterns": patterns or [],
                "max_test_seconds": MAX_TEST_SECONDS,
                "tests_left_out": left_out,
            }
        )
    )
    return 0


def preload_session_fixtures() -> None:
    """Fill ``tests/builders.py``'s ``PRELOADED`` in the fork server (after its warm-up has imported the tests), so
    that the mutants' sessions, forked from it, share one ``sim_mini`` instead of each generating the mini dataset
    (~5 s a session). It is made by the unmutated code, in a cache folder of its own (``mutants/preloaded-cache``);
    ``mutants/preloaded.txt`` says what was preloaded."""
    builders = sys.modules.get("builders")
    if getattr(builders, "__file__", None) != str(MUTANTS / "tests" / "builders.py") or not hasattr(
        builders, "PRELOADED"
    ):
        (MUTANTS / "preloaded.txt").write_text(f"nothing: no tests/builders.py with PRELOADED ({builders!r})\n")
        return
    import bimanual_bench

    before = os.environ.get("BIMANUAL_BENCH_CACHE")
    os.environ["BIMANUAL_BENCH_CACHE"] = str(MUTANTS / "preloaded-cache")
    try:
        builders.PRELOADED["sim_mini"] = bimanual_bench.load_dataset("bimacs-sim-mini-v1", progress=False)
    finally:
        if before is None:
            os.environ.pop("BIMANUAL_BENCH_CACHE")
        else:
            os.environ["BIMANUAL_BENCH_CACHE"] = before
    (MUTANTS / "preloaded.txt").write_text(f"sim_mini from {bimanual_bench.__file__}\n")


def cpu_seconds() -> float:
    """CPU seconds used so far by this process and its waited-for descendants (mutmut's fork server, its
    mutants' processes)."""
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``) and the number of cores this process may use."""
    name = platform.processor() or "unknown CPU"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                name = line.partition(":")[2].strip()
                break
    return f"{name}, {len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()} cores"


def verdicts(root: Path = MUTANTS) -> dict[str, int | None]:
    """Every mutant's mutmut exit code (None: not run), from the ``*.meta`` files of a run."""
    found: dict[str, int | None] = {}
    for meta in sorted(root.rglob("*.py.meta")):
        found.update(json.loads(meta.read_text())["exit_code_by_key"])
    return found


def load_survivors(path: Path = SURVIVORS) -> dict[str, dict]:
    """The recorded survivors: mutant name → ``{"equivalent": bool, "reason": str}``."""
    return tomllib.loads(path.read_text())["survivor"] if path.exists() else {}


def table(codes: dict[str, int | None], survivors: dict[str, dict], run_info: dict | None = None) -> str:
    """The Markdown table of a run: per module, the verdict counts and the kill rate; then every survivor."""
    if not codes:
        raise SystemExit("no mutants found: run `python tools/mutate.py run` first")
    rows = []
    totals: Counter = Counter()
    listed = []
    for key in MODULES:
        mine = {name: code for name, code in codes.items() if module_of(name) == key}
        if not mine:
            continue
        c = Counter()
        for name, code in mine.items():
            if code is None:
                c["not run"] += 1
            elif code in KILLED:
                c["killed"] += 1
            elif code in TIMEOUT:
                c["timeout"] += 1
            elif code in NO_TESTS:
                c["no tests"] += 1
            elif code == 0:
                c["survived"] += 1
                note = survivors.get(name, {})
                c["equivalent"] += bool(note.get("equivalent"))
                listed.append((name, note))
            else:
                c["other"] += 1
        c["mutants"] = len(mine)
        totals.update(c)
        rows.append((key, c))
    rows.append(("**all**", totals))

    def rate(c: Counter) -> str:
        judged = c["mutants"] - c["not run"] - c["equivalent"]
        return f"{100 * (c['killed'] + c['timeout']) / judged:.1f} %" if judged else "–"

    cols = ("mutants", "not run", "killed", "timeout", "survived", "equivalent", "no tests", "other")
    out = []
    if run_info:
        parts = run_info.get("parts") or [{"seconds": run_info["seconds"], "patterns": run_info.get("patterns", [])}]
        minutes, seconds = divmod(sum(part["seconds"] for part in parts), 60)
        patterns = run_info.get("patterns") or []
        if patterns or run_info.get("resumed"):
            command = " ".join(["python tools/mutate.py run", *(["--resume"] if not patterns else []), *patterns])
            scope = f" in {len(parts)} parts (the time is their sum; the last part's command is shown)"
        else:
            command, scope = "make mutate", ""
        loads = [part["load"] for part in parts if part.get("load") is not None]
        load = f", load average {max(loads):.1f} at the end" if loads else ""
        out += [
            f"`{command}`: {minutes} min {seconds:02d} s with {run_info['max_children']} workers on "
            f"{run_info['cpu']}{load}{scope}.",
        ]
        timed = [part for part in parts if part.get("mutants_run") and part.get("mutants_seconds")]
        if timed:
            n = sum(part["mutants_run"] for part in timed)
            wall = sum(part["mutants_seconds"] for part in timed)
            cpu = sum(part["mutants_cpu_seconds"] for part in timed)
            out[-1] += (
                f" The {n} mutants run took {wall // 60} min {wall % 60:02d} s of it: {n / wall:.2f} mutants/s, and"
                f" {cpu / n:.2f} CPU-s each ({run_info['max_children'] / (cpu / n):.1f} mutants/s where"
                f" {run_info['max_children']} cores are free)."
            )
        left_out = run_info.get("tests_left_out") or []
        if left_out:
            out[-1] += (
                f" {len(left_out)} tests of the modules' own files took over {run_info['max_test_seconds']} s in the"
                " stats run and were not run against mutants (`mutants/run.json` names them)."
            )
        out += [""]
    out += [
        "| module | " + " | ".join(cols) + " | kill rate |",
        "|---|" + "---:|" * (len(cols) + 1),
    ]
    for key, c in rows:
        shown = key if key.startswith("*") else f"`{module_name(key)}`"
        out.append(f"| {shown} | " + " | ".join(str(c[k]) for k in cols))
        out[-1] += f" | {rate(c)} |"
    out += [
        "",
        "Kill rate: (killed + timeout) / (mutants − not run − equivalent); *no tests*: no test of the module's"
        " own files (under the time limit) calls the function; *other*: mutmut's suspicious or segfault."
        " Survivors (`.venv/bin/mutmut show NAME` prints the change):",
        "",
        "| survivor | equivalent | reason |",
        "|---|---|---|",
    ]
    later = sum(note.get("reason", "").startswith("killed by") for _, note in listed)
    unjudged = sum("reason" not in note for _, note in listed)
    out[-4] += (
        f" {later} of the {len(listed)} survivors are killed by tests added after the run (not counted above),"
        f" {unjudged} have no recorded reason yet."
    )
    for name, note in sorted(listed):
        reason = note.get("reason", "**no reason recorded**").replace("|", "\\|")
        out.append(f"| `{name}` | {'yes' if note.get('equivalent') else 'no'} | {reason} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="mutmut run over MODULES (each mutant against its package's tests), then table")
    r.add_argument("--resume", action="store_true", help="keep the mutants/ folder of an earlier run")
    r.add_argument("--max-children", type=int, default=2, help="worker processes (default 2)")
    r.add_argument("patterns", nargs="*", help="only these mutants (fnmatch on names; implies keeping mutants/)")
    r.add_argument("--out", type=Path, default=MUTANTS / "kill_rates.md", help="where the table goes")
    t = sub.add_parser("table", help="the table of the last run")
    t.add_argument("--out", type=Path, default=MUTANTS / "kill_rates.md", help="where the table goes")
    args = p.parse_args(argv)
    if args.command == "run":
        run(args.resume or bool(args.patterns), args.max_children, args.patterns)
    info = MUTANTS / "run.json"
    text = table(verdicts(), load_survivors(), json.loads(info.read_text()) if info.exists() else None)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
