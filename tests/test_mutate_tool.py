"""tools/mutate.py (``make mutate``): which tests a mutant runs against, and how the table counts a run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("mutate_tool", REPO / "tools" / "mutate.py")
mutate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mutate)


def test_module_names_and_the_module_of_a_mutant():
    assert mutate.module_name("bimanual_bench/scoring/*") == "bimanual_bench.scoring"
    assert mutate.module_name("bimanual_bench/leaderboard/entries.py") == "bimanual_bench.leaderboard.entries"
    assert mutate.module_of("bimanual_bench.scoring.framewise.x_accuracy__mutmut_3") == "bimanual_bench/scoring/*"
    assert mutate.module_of("bimanual_bench.splits.x_parse_folds__mutmut_7") == "bimanual_bench/splits.py"
    # A class method's mangled name, and a module whose name starts like another's (splits vs splitsx).
    assert mutate.module_of("baselines.early_stopping.xǁEarlyStoppingǁcheck__mutmut_1") == "baselines/early_stopping.py"
    with pytest.raises(KeyError, match="bimanual_bench.splitsx.x_f__mutmut_1: in none of the mutated modules"):
        mutate.module_of("bimanual_bench.splitsx.x_f__mutmut_1")


def test_every_mutated_file_and_test_path_exists():
    for source, tests in mutate.MODULES.items():
        assert list(REPO.glob(source)), source
        for path in tests:
            assert (REPO / path).exists(), path
    assert len(mutate.test_paths()) == len(set(mutate.test_paths()))


def test_restrict_keeps_the_modules_own_tests_under_the_time_limit():
    tests = {
        "bimanual_bench.splits.x_parse_folds": {
            "tests/data/test_splits.py::test_a",
            "tests/data/test_splits.py::test_slow",
            "tests/env/test_env.py::test_b",
        },
        "bimanual_bench.env.x_reset": {"tests/env/test_env.py::test_b", "tests/data/test_splits.py::test_a"},
    }
    durations = {
        "tests/data/test_splits.py::test_a": 0.1,
        "tests/data/test_splits.py::test_slow": 2.5,
        "tests/env/test_env.py::test_b": 2.0,  # at the limit: kept
    }
    left_out = mutate.restrict(tests, durations, max_seconds=2.0)
    assert left_out == ["tests/data/test_splits.py::test_slow"]
    assert tests == {
        "bimanual_bench.splits.x_parse_folds": {"tests/data/test_splits.py::test_a"},
        "bimanual_bench.env.x_reset": {"tests/env/test_env.py::test_b"},
    }


def test_the_table_counts_equivalent_survivors_out_of_the_kill_rate():
    codes = {
        "bimanual_bench.splits.x_f__mutmut_1": 1,  # killed
        "bimanual_bench.splits.x_f__mutmut_2": 1,
        "bimanual_bench.splits.x_f__mutmut_3": 0,  # survived, equivalent
        "bimanual_bench.splits.x_f__mutmut_4": 0,  # survived, a gap
        "bimanual_bench.splits.x_f__mutmut_5": -24,  # timeout
        "bimanual_bench.splits.x_f__mutmut_6": None,  # not run
        "bimanual_bench.splits.x_f__mutmut_7": 33,  # no tests
    }
    survivors = {"bimanual_bench.splits.x_f__mutmut_3": {"equivalent": True, "reason": "same value"}}
    text = mutate.table(codes, survivors)
    # judged: 7 - 1 not run - 1 equivalent = 5; killed 2 + timeout 1 = 3 -> 60.0 %
    assert "| `bimanual_bench.splits` | 7 | 1 | 2 | 1 | 2 | 1 | 1 | 0 | 60.0 % |" in text
    assert "| `bimanual_bench.splits.x_f__mutmut_3` | yes | same value |" in text
    assert "| `bimanual_bench.splits.x_f__mutmut_4` | no | **no reason recorded** |" in text


def test_the_table_header_gives_the_time_the_rate_and_the_tests_left_out():
    info = {
        "seconds": 600,
        "max_children": 2,
        "cpu": "AMD EPYC, 2 cores",
        "resumed": True,
        "patterns": [],
        "max_test_seconds": 2.0,
        "tests_left_out": ["tests/a.py::t1", "tests/a.py::t2"],
        "parts": [
            {"seconds": 300, "patterns": [], "load": 4.0, "mutants_run": 0, "mutants_seconds": None},
            {
                "seconds": 600,
                "patterns": [],
                "load": 8.5,
                "mutants_seconds": 500,
                "mutants_cpu_seconds": 400,
                "mutants_run": 1000,
            },
        ],
    }
    header = mutate.table({"bimanual_bench.splits.x_f__mutmut_1": 1}, {}, info).splitlines()[0]
    assert header == (
        "`python tools/mutate.py run --resume`: 15 min 00 s with 2 workers on AMD EPYC, 2 cores, load average 8.5 at"
        " the end in 2 parts (the time is their sum; the last part's command is shown). The 1000 mutants run took"
        " 8 min 20 s of it: 2.00 mutants/s, and 0.40 CPU-s each (5.0 mutants/s where 2 cores are free). 2 tests of"
        " the modules' own files took over 2.0 s in the stats run and were not run against mutants (`mutants/run.json`"
        " names them)."
    )
