# Two commands for a new machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint pytest test-slow bench clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# the CPU build of torch first, from the constraints file (a bare torch pulls CUDA)
	$(BIN)/python -m pip install --quiet -c constraints.txt torch
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

## set up .venv if needed and run the slope demo (writes out/slope_demo.png)
demo: $(STAMP)
	$(BIN)/python examples/slope_demo.py --out out

## set up .venv if needed, lint, type-check and run the default test suite
test: $(STAMP) lint pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy hexplan

pytest: $(STAMP)
	$(BIN)/python -m pytest -q

## the long physics / learning tests
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

## every benchmark, each figure printed beside its DESIGN.md budget
bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
