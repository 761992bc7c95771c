# The project's commands on a fresh machine with Python >= 3.10 (docs/setup.md):
#
#   make reproduce    set up (once), then the main job: the paper's Tables I and II on bimacs-sim-v2
#   make test         set up (once), then what CI runs: ruff, the tests and benchmarks, leaderboard verify
#   make first-run    set up (once), then a one-minute run on bimacs-sim-mini-v2
#   make mutate       set up (once), then mutation testing of the scorer and the data guards (not in CI; docs/setup.md)
#
# Setting up makes the virtual environment .venv (or VENV=DIR) and installs the project into it; it runs again only
# when pyproject.toml is newer than the environment's stamp file (.venv/.installed).

PYTHON ?= python3
VENV ?= .venv
# Where no GPU is present (no nvidia-smi), torch is installed from TORCH_SPEC before the project, so that pip does not
# fetch a multi-GB CUDA build for pyproject.toml's range. On the project's machines torch==2.13.0 is a local CPU wheel;
# elsewhere: make test TORCH_SPEC="torch --index-url https://download.pytorch.org/whl/cpu"
TORCH_SPEC ?= torch==2.13.0
PYTEST_ARGS ?=
# The suite runs on every core (pytest-xdist), each test file on one worker (its module fixtures built once);
# PYTEST_WORKERS=0 runs it in this one process.
PYTEST_WORKERS ?= auto
OUT ?= runs/quick

BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The recipes' commands (and the Ray workers they start) find the environment's programs first, as if activated.
export PATH := $(abspath $(BIN)):$(PATH)
export VIRTUAL_ENV := $(abspath $(VENV))

.PHONY: help setup test reproduce first-run mutate

help:
	@sed -n '1,9s/^# \{0,1\}//p' Makefile

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	if command -v nvidia-smi >/dev/null 2>&1; then \
	    echo "nvidia-smi found: torch as pyproject.toml resolves it (a CUDA build)"; \
	else \
	    $(BIN)/python -m pip install --quiet $(TORCH_SPEC); \
	fi
	$(BIN)/python -m pip install --quiet -e ".[dev,ray,pyg]"
	$(BIN)/python -c "import torch, ray, torch_geometric as pyg; print('torch', torch.__version__, '| ray', ray.__version__, '| torch_geometric', pyg.__version__)"
	touch $@

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	@# pytest exits 5 when it collects nothing: that is a failure here too.
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadfile $(PYTEST_ARGS); status=$$?; \
	if [ $$status -eq 5 ]; then echo "make test: no tests were collected" >&2; exit 1; fi; exit $$status
	@# Every leaderboard entry is re-scored from its predictions; a stored score that differs fails.
	$(BIN)/bimanual-bench leaderboard verify

reproduce: $(STAMP)
	$(BIN)/bimanual-bench-baselines reproduce --dataset bimacs-sim-v2 --preset quick --out $(OUT) --threads 1 \
	    --executor ray

first-run: $(STAMP)
	$(BIN)/bimanual-bench-baselines reproduce --dataset bimacs-sim-mini-v2 --preset quick --folds 1 \
	    --models reference,no-temporal --out runs/first --threads 1

# Mutation testing (docs/setup.md): each mutant against its own module's test files, two workers; the table of the run
# goes into docs/setup.md's block "mutation". By hand before a release, not in CI.
mutate: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python tools/mutate.py run --max-children 2
	$(BIN)/python tools/readme_tables.py --block mutation=mutants/kill_rates.md
