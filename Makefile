# Every target sets itself up: it creates .venv and installs dtmgen with its test tools
# when that has not been done (or pyproject.toml changed since).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint regenerate bench clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "dtmgen needs Python 3.11 or newer"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)  ## the main job: regenerate the shipped solvers, recompute the thesis tables beside its numbers
	$(BIN)/dtmgen generate --shipped --out generated
	$(BIN)/dtmgen reproduce --out docs

test: $(STAMP)  ## the test suite (under 10 minutes)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check dtmgen tests generated

bench: $(STAMP)  ## benchmarks: figures go to docs/benchmarks.md (verify_scenes.py writes docs/verification.md)
	$(BIN)/python benchmarks/codegen_speed.py
	$(BIN)/python benchmarks/solve_scaling.py
	$(BIN)/python benchmarks/local_solve.py
	$(BIN)/python benchmarks/lu_ordering.py
	$(BIN)/python benchmarks/direct_solvers.py
	$(BIN)/python benchmarks/band_limits.py
	$(BIN)/python benchmarks/superlu_mode.py
	$(BIN)/python benchmarks/band_order.py
	$(BIN)/python benchmarks/krylov_solvers.py
	$(BIN)/python benchmarks/neighbour_search.py
	$(BIN)/python benchmarks/lattice_supports.py
	$(BIN)/python benchmarks/pattern_sharing.py
	$(BIN)/python benchmarks/kernel_cache.py
	$(BIN)/python benchmarks/thesis_times.py
	$(BIN)/python benchmarks/thesis_floor.py
	$(BIN)/python benchmarks/two_hop_product.py
	$(BIN)/python benchmarks/blas_threads.py
	$(BIN)/python benchmarks/condition_estimate.py
	$(BIN)/python benchmarks/negligible_entries.py
	$(BIN)/python benchmarks/allocator.py
	$(BIN)/python benchmarks/warm_start.py
	$(BIN)/python benchmarks/sweep_scaling.py
	$(BIN)/python benchmarks/trade_poisson2d.py
	$(BIN)/python benchmarks/stability_maps.py
	$(BIN)/python benchmarks/stability_report.py
	$(BIN)/python benchmarks/jitter_convergence.py
	$(BIN)/python benchmarks/scale.py
	$(BIN)/python benchmarks/variable_coefficients.py
	$(BIN)/python benchmarks/support_ladder.py
	$(BIN)/python benchmarks/verify_scenes.py
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/fem_compare.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
