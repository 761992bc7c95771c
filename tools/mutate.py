"""Mutation testing of the modules that decide scores and guard data (``make mutate``; docs/setup.md).

    python tools/mutate.py run [--resume] [--max-children 1]     mutmut over MODULES, then the table
    python tools/mutate.py table [--out FILE]                    the table of the last run (mutants/*.meta)

``run`` is ``mutmut run`` (the configuration is ``[tool.mutmut]`` in pyproject.toml) with one change: each mutant
runs against the tests of its own package only (:data:`MODULES`), not every test that happens to call the mutated
function. mutmut 3 picks a mutant's tests by which tests call the function; this script keeps, of those, the ones
under the module's test paths. Without ``--resume`` it starts afresh (``rm -rf mutants``), so the table is one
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
    "bimanual_bench.scoring": ("tests/scoring/",),
    "bimanual_bench.splits": ("tests/data/",),
    "bimanual_bench.registry": ("tests/data/",),
    "bimanual_bench.atomic": ("tests/data/",),
    "bimanual_bench.samples": ("tests/adapters/", "tests/env/"),
    "bimanual_bench.env": ("tests/env/",),
    "bimanual_bench.graphs": ("tests/graphs/",),
    "bimanual_bench.predictions": ("tests/leaderboard/", "tests/scoring/", "tests/env/test_evaluation.py"),
    "bimanual_bench.leaderboard.entries": ("tests/leaderboard/",),
    "bimanual_bench.jsonread": ("tests/test_hardening_regular_files.py",),
    "baselines.early_stopping": ("tests/baselines/test_baselines_early_stopping.py",),
}
"""Each mutated module (or package) and the test paths its mutants run against."""

KILLED = {1, 3}  # a failing test; pytest's internal error
TIMEOUT = {36, -24, 24, 152, 255}
NO_TESTS = {5, 33}


def module_of(name: str) -> str:
    """The :data:`MODULES` key of a mutant or mangled function name (``pkg.mod.x_func__mutmut_3``)."""
    dotted = name.partition("__mutmut_")[0].rpartition(".")[0]
    for key in sorted(MODULES, key=len, reverse=True):
        if dotted == key or dotted.startswith(key + "."):
            return key
    raise KeyError(f"{name}: in none of the mutated modules {sorted(MODULES)}")


def restrict(tests_by_function: dict[str, set[str]]) -> None:
    """Keep, for each function, only the tests under its module's test paths (in place)."""
    for name, tests in tests_by_function.items():
        paths = MODULES[module_of(name)]
        tests_by_function[name] = {t for t in tests if t.startswith(paths)}


def run(resume: bool, max_children: int, patterns: list[str] | None = None) -> int:
    """``mutmut run`` with :func:`restrict` applied to its test selection; ``patterns``: only the mutants whose
    names match (``bimanual_bench.splits.*``), run again even where they have a result."""
    import mutmut.__main__ as mm
    from mutmut.state import state

    if not resume and MUTANTS.exists():
        shutil.rmtree(MUTANTS)
    original = mm.collect_or_load_stats

    def collect_then_restrict(*args, **kwargs):
        original(*args, **kwargs)
        restrict(state().tests_by_mangled_function_name)

    mm.collect_or_load_stats = collect_then_restrict

    # A fresh stats run has just run every selected test on the unmutated code and stops the run if one fails
    # (mutmut's run_stats_collection), so mutmut's "clean tests" run after it would only repeat it (~10 min here).
    stats_ran = []
    original_stats = mm.run_stats_collection

    def stats_then_note(*args, **kwargs):
        original_stats(*args, **kwargs)
        stats_ran.append(kwargs.get("tests", args[1] if len(args) > 1 else None) is None)

    original_runner = mm.get_mutant_runner

    def runner_without_repeat(*args, **kwargs):
        runner = original_runner(*args, **kwargs)
        clean = runner.run_clean_tests
        runner.run_clean_tests = lambda tests: 0 if stats_ran and all(stats_ran) else clean(tests)
        return runner

    mm.run_stats_collection = stats_then_note
    mm.get_mutant_runner = runner_without_repeat
    start = time.monotonic()
    os.chdir(REPO)  # mutmut reads pyproject.toml and writes mutants/ in the working directory
    mm.cli(["run", "--max-children", str(max_children), *(patterns or [])], standalone_mode=False)
    seconds = round(time.monotonic() - start)
    (MUTANTS / "run.json").write_text(
        json.dumps(
            {
                "seconds": seconds,
                "max_children": max_children,
                "cpu": cpu_name(),
                "resumed": resume,
                "patterns": patterns or [],
            }
        )
    )
    return 0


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
        minutes, seconds = divmod(run_info["seconds"], 60)
        patterns = run_info.get("patterns") or []
        if patterns or run_info.get("resumed"):
            command = " ".join(["python tools/mutate.py run", *(["--resume"] if not patterns else []), *patterns])
            scope = " (resumed: the time is this last part's; the counts are every part's)"
        else:
            command, scope = "make mutate", ""
        out += [
            f"`{command}`: {minutes} min {seconds:02d} s with {run_info['max_children']} worker on "
            f"{run_info['cpu']}{scope}.",
            "",
        ]
    out += [
        "| module | " + " | ".join(cols) + " | kill rate |",
        "|---|" + "---:|" * (len(cols) + 1),
    ]
    for key, c in rows:
        out.append(f"| {key if key.startswith('*') else f'`{key}`'} | " + " | ".join(str(c[k]) for k in cols))
        out[-1] += f" | {rate(c)} |"
    out += [
        "",
        "Kill rate: (killed + timeout) / (mutants − not run − equivalent); *no tests*: no test of the module's"
        " package calls the function; *other*: mutmut's suspicious or segfault. Survivors (`.venv/bin/mutmut show"
        " NAME` prints the change):",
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
    r.add_argument("--max-children", type=int, default=1, help="worker processes (default 1)")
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
