# The two commands of the README: `make demo` (train, evaluate, plot) and `make test` (lint, types, tests).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN_STAMP := $(VENV)/.installed-run

.PHONY: install demo test test-slow benchmarl test-benchmarl fuzz soak bench clean

# The demo needs only the package (a few hundred MB with the CPU torch); the tests need the dev stack too.
$(RUN_STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# The CPU build of PyTorch, pinned: a looser requirement can pull a multi-GB CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e . torch==2.13.0
	touch $(RUN_STAMP)

$(STAMP): $(RUN_STAMP)
	$(BIN)/python -m pip install -q -e '.[dev]' torch==2.13.0
	touch $(STAMP)

install: $(STAMP)

demo: $(RUN_STAMP)
	$(BIN)/dqtcp train --preset paper-single --seed 0 --out runs/demo --force
	$(BIN)/dqtcp evaluate runs/demo
	@echo "Fig. 5-style plot: runs/demo/reward.png"

# The README's test command: lint, types and every test but the slow ones (a few minutes on 2 cores).
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks scripts
	$(BIN)/ruff format --check src tests benchmarks scripts
	$(BIN)/mypy
	MPLBACKEND=Agg $(BIN)/pytest -q -m "not slow"

# The slow checks (learning to a bar, SIGKILLed runs and sweeps, the wheel, settings at their limits); CI runs them.
test-slow: $(STAMP)
	MPLBACKEND=Agg $(BIN)/pytest -q -m slow

# The fuzz tests with 20,000 examples each instead of the test command's 500 (a few minutes).
fuzz: $(STAMP)
	MPLBACKEND=Agg $(BIN)/pytest -q tests/test_fuzz.py --hypothesis-profile=long --hypothesis-show-statistics

soak: $(STAMP)
	$(BIN)/python -m benchmarks.soak

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[bench]'
	$(BIN)/python -m benchmarks

# BenchMARL pins torchrl 0.11, the torchrl extra 0.15: the BenchMARL task gets a venv of its own.
BENCHMARL_VENV := .venv-benchmarl
$(BENCHMARL_VENV)/.installed: pyproject.toml
	test -x $(BENCHMARL_VENV)/bin/python || $(PYTHON) -m venv $(BENCHMARL_VENV)
	$(BENCHMARL_VENV)/bin/python -m pip install -q torch==2.13.0
	$(BENCHMARL_VENV)/bin/python -m pip install -q -e '.[benchmarl]' pytest hypothesis torch==2.13.0
	touch $@

benchmarl: $(BENCHMARL_VENV)/.installed

test-benchmarl: $(BENCHMARL_VENV)/.installed
	MPLBACKEND=Agg $(BENCHMARL_VENV)/bin/pytest -q -p no:cacheprovider tests/test_benchmarl.py tests/test_torchrl.py

clean:
	rm -rf $(VENV) $(BENCHMARL_VENV) runs .pytest_cache .mypy_cache .ruff_cache
