# Every target sets itself up: it creates .venv and installs dtmgen with its test tools
# when that has not been done (or pyproject.toml changed since).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast wheel-check lint regenerate bench bench-quick clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "dtmgen needs Python 3.11 or newer"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,fast]'  # fast: numba, so the compiled local solve's tests run
	@touch $(STAMP)

demo: $(STAMP)  ## the main job: regenerate the shipped solvers, recompute the thesis tables beside its numbers
	$(BIN)/dtmgen generate --shipped --out generated
	$(BIN)/dtmgen reproduce --out docs

test: $(STAMP)  ## the whole test suite over every core, then the installed wheel solving three scenes
	$(BIN)/python -m pytest -n auto
	PYTHON=$(BIN)/python bash .ci/wheel_check

test-fast: $(STAMP)  ## the edit loop: every test not marked slow, over every core
	$(BIN)/python -m pytest -n auto -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check dtmgen tests generated benchmarks

bench: $(STAMP)  ## every benchmark at full size, its peers installed (long): records in benchmarks/records/full
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/run.py

bench-quick: $(STAMP)  ## every benchmark's quick mode, small cases (about 3 minutes); a missing peer is a skip
	$(BIN)/python benchmarks/run.py --quick

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
