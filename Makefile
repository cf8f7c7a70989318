# Two entry points for a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench clean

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

bench: $(STAMP)
	$(BIN)/python benchmarks/qp_solve.py

clean:
	rm -rf $(VENV) build dist videos/*.mp4 videos/*.json
