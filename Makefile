# Two entry points: `make demo` (main job on built-in defaults) and `make test`.
# Each creates .venv with the interpreter found as python3 and installs what it needs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,plot,ems]"
	touch $(STAMP)

.PHONY: demo test bench figures
demo: $(STAMP)
	$(BIN)/drivelines show generic_flexible --exact --modal
	$(BIN)/ems label spark_ev
	$(BIN)/python examples/bevx_ems.py

# Fail fast: lint and format (ruff, config in pyproject.toml), types of both packages (mypy),
# then the tests.
test: $(STAMP)
	@echo "ruff check . and ruff format --check . (lint and format: drivelines, ems, tests, examples, benchmarks)"
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	@echo "mypy (types: the packages drivelines and ems, [tool.mypy] in pyproject.toml)"
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_compile.py
	$(BIN)/python benchmarks/bench_verdicts.py
	$(BIN)/python benchmarks/bench_fmu.py
	$(BIN)/python benchmarks/bench_dp.py
	$(BIN)/python benchmarks/bench_ems.py
	$(BIN)/python benchmarks/bench_tuning.py
	-$(BIN)/python benchmarks/bench_bev_vs_fastsim.py
	-$(BIN)/python benchmarks/bench_mpc.py
	-$(BIN)/python benchmarks/bench_hybrids_vs_fastsim.py

# Every figure of the docs: re-run the commands into benchmarks/figures_reference.json (minutes),
# then render the result tables of docs/ems.md from it (tests/ems/test_docs_tables.py checks them).
figures: $(STAMP)
	$(BIN)/python benchmarks/figures.py --write
	$(BIN)/python benchmarks/ems_tables.py --write
