# Two commands for a researcher: `make figures` and `make test`. Each builds .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup test figures bench clean-data help
help:
	@echo "make figures  - run the paper's experiments (full scale; QUICK=1 for a small run), execute the notebooks, write paper/"
	@echo "make test     - run the test suite"
	@echo "make bench    - run the benchmarks under benchmarks/"
	@echo "make setup    - only build the virtual environment"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

figures: $(STAMP)
	$(BIN)/replication figures $(if $(QUICK),--quick)

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_training.py
	$(BIN)/python benchmarks/bench_logging.py
