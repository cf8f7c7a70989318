# Two entry points for a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench scaling stress fuzz clean

# Re-installs whenever pyproject.toml changes (dependencies, extras, package layout).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mjnav run circle_15 --video videos/circle_15.mp4 --metrics videos/circle_15.json

lint: $(STAMP)
	$(BIN)/ruff check mjnav tests
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -n 2 --dist loadgroup -q

# The full stress suite (every family, seeds 0-4, sensor noise off and on; about 8-10 min on 2 cores).
# `make test` runs its short version (tests/test_safety.py, as `mjnav stress --quick`).
stress: $(STAMP)
	$(BIN)/mjnav stress --seeds 0-4 --json videos/stress.json --markdown

bench: $(STAMP)
	$(BIN)/python benchmarks/qp_solve.py

# Cost per robot against N (10, 100, 1000 MuJoCo robots; 10,000 ideal); about 10 min on 2 cores.
scaling: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/scaling.py

clean:
	rm -rf $(VENV) build dist videos/*.mp4 videos/*.json

# The long fuzz run: mutated shipped scenes through validate and a short run; prints the counts
# (clean error / accepted / traceback / hang / memory / escape). `make test` runs a short one.
fuzz: $(STAMP)
	$(BIN)/python -m mjnav.fuzz --cases 3000 --seed 1 --verbose
