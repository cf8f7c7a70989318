# Two entry points for a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Every install here takes the tested versions (`make constraints` refreshes them).
CONSTRAINTS := constraints.txt
INSTALL := $(BIN)/python -m pip install --quiet -c $(CONSTRAINTS)
# One venv: the demo's install is the package and numba ([fast]); the tests add the dev tools on top.
DEMO_STAMP := $(VENV)/.installed-demo
DEV_STAMP := $(VENV)/.installed-dev
# The newest versions pyproject.toml allows, unpinned (`make test-latest`, `make constraints`).
LATEST ?= .venv-latest

.PHONY: demo test test-latest constraints lint docs bench scaling stress fuzz clean

# Re-installs whenever pyproject.toml (dependencies, extras, package layout) or the pins change.
$(DEMO_STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(INSTALL) --upgrade pip
	$(INSTALL) -e '.[fast]'
	touch $@

$(DEV_STAMP): $(DEMO_STAMP)
	$(INSTALL) -e '.[dev]'
	touch $@

demo: $(DEMO_STAMP)
	$(BIN)/mjnav run circle_15 --video videos/circle_15.mp4 --metrics videos/circle_15.json

lint: $(DEV_STAMP)
	$(BIN)/ruff check mjnav tests
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -n 2 --dist loadgroup -q

# The documentation site into site/ (warnings are errors; tests/test_docs.py builds it too).
docs: $(DEV_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# The newest versions pyproject.toml allows, unpinned: eager upgrades in $(LATEST).
define latest_venv
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[dev]'
endef

# Drift: the test suite on the newest versions, after listing those that differ from the pins.
# About the time of `make test`, plus the install.
test-latest:
	$(latest_venv)
	@$(LATEST)/bin/python -m pip freeze --all --exclude mjnav | grep -vxF -f $(CONSTRAINTS) \
		| sed 's/^/not as pinned in $(CONSTRAINTS): /' || true
	$(LATEST)/bin/python -m pytest -n 2 --dist loadgroup -q

# Pins the newest versions (from a fresh $(LATEST): no stale package), keeping the file's header;
# then `make test`, and commit constraints.txt with whatever the new versions needed.
constraints:
	rm -rf $(LATEST)
	$(latest_venv)
	{ grep '^#' $(CONSTRAINTS); $(LATEST)/bin/python -m pip freeze --all --exclude mjnav; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)

# The full stress suite (every family, seeds 0-4, sensor noise off and on; about 10 min on 2 cores).
# `make test` runs its short version (tests/test_safety.py, as `mjnav stress --quick`).
stress: $(DEMO_STAMP)
	$(BIN)/mjnav stress --seeds 0-4 --json videos/stress.json --markdown

bench: $(DEMO_STAMP)
	$(BIN)/python benchmarks/qp_solve.py

# Cost per robot against N (10, 100, 1000 MuJoCo robots; 10,000 ideal); about 10 min on 2 cores.
scaling: $(DEMO_STAMP)
	$(INSTALL) -e '.[bench]'
	$(BIN)/python benchmarks/scaling.py

clean:
	rm -rf $(VENV) $(LATEST) build dist videos/*.mp4 videos/*.json

# The long fuzz run: mutated shipped scenes through validate and a short run; prints the counts
# (clean error / accepted / traceback / hang / memory / escape). `make test` runs a short one.
fuzz: $(DEMO_STAMP)
	$(BIN)/python -m mjnav.fuzz --cases 3000 --seed 1 --verbose
