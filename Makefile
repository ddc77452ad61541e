# Two commands for a new machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint pytest test-slow bench policies evaluate clean

KINDS      := flat slope trench step_up step_down mixed
POLICY_DIR := hexplan/rl/policies
# training and evaluation take one CPU code path on every x86-64 machine (hexplan/pinned.py)
PINNED     := $(BIN)/python -m hexplan.pinned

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

## retrain the shipped gait policies: flat first, then the others from it, two at a time
## (each run is seeded, single-threaded and pinned: the same bytes on any x86-64 machine;
## the kinds with several TRAIN_SEEDS train one network per seed, an ensemble; about an hour)
policies: $(STAMP)
	$(MAKE) policy-flat
	$(MAKE) -j2 $(addprefix policy-,$(filter-out flat,$(KINDS)))
	$(BIN)/python -m hexplan.rl.train --summary $(POLICY_DIR) > docs/training/summary.md

policy-%: $(STAMP)
	$(PINNED) $(BIN)/python -m hexplan.rl.train --terrain $* --out $(POLICY_DIR) --figures docs/training

## the learned policies beside the classical and tripod planners on 100 unseen terrains per kind
evaluate: $(STAMP)
	$(PINNED) $(BIN)/python -m hexplan.rl.evaluate --episodes 100 --jobs 2 --out docs/policy_evaluation.md

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
