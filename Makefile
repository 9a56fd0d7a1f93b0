# Two commands on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev

.PHONY: run test lint typecheck pytest bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# setup.py builds the compiled kernels (PSC, echo geometry): a changed source is built again
KERNEL := setup.py $(wildcard sonard/*.h sonard/*/*.c)

$(STAMP): pyproject.toml $(KERNEL) | $(BIN)/python
	$(BIN)/pip install -q -e .
	touch $@

$(DEVSTAMP): pyproject.toml $(KERNEL) | $(BIN)/python
	$(BIN)/pip install -q -e '.[dev]'
	touch $@ $(STAMP)

run: $(STAMP)
	$(BIN)/sonard run $(if $(CONFIG),--config $(CONFIG),)

lint: $(DEVSTAMP)
	$(BIN)/ruff check sonard tests tools
	$(BIN)/mypy sonard

# the suite in parallel (pytest-xdist, one worker per core; a test file stays on one worker,
# so its module fixtures are built once): on a 2-core CI machine about half the time
JOBS ?= auto
pytest: $(DEVSTAMP)
	$(BIN)/python -m pytest -q -n $(JOBS) --dist loadfile

test: lint pytest

bench: $(DEVSTAMP)
	for b in tools/bench_*.py; do $(BIN)/python $$b || exit $$?; done

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
