# cosim — two commands on a fresh machine: `make scenario NAME=corridor8` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
NAME   ?= corridor8
# `make sweep` alone runs green_split; `make sweep NAME=platoon_size` picks another sweep.
SWEEP_NAME := $(if $(filter command line environment,$(origin NAME)),$(NAME),green_split)

.PHONY: install scenario test bench sweep clean help

help:
	@echo "make scenario NAME=corridor8   run every controller + energy stage + figures into runs/NAME/"
	@echo "make test                      run the test suite (real SUMO, real CasADi)"
	@echo "make bench                     write benchmark figures to bench/results/*.json"
	@echo "make sweep NAME=green_split    run scenarios/sweeps/NAME.toml on every core"

# The environment is (re)built whenever the pinned requirements or the package metadata change.
$(STAMP): requirements.lock pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

install: $(STAMP)

scenario: $(STAMP)
	$(BIN)/cosim scenario scenarios/$(NAME).toml

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile

bench: $(STAMP)
	$(BIN)/python -m bench.run

sweep: $(STAMP)
	$(BIN)/cosim sweep scenarios/sweeps/$(SWEEP_NAME).toml

clean:
	rm -rf runs bench/results .cache
