# Two commands for a researcher: `make figures` and `make test`. Each builds .venv on first use,
# from the pinned, hashed requirements.lock (refresh it with `make lock`).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup test test-fast figures bench lock clean-data help
help:
	@echo "make figures    - run the paper's experiments (full scale; QUICK=1 for a small run; SCHEDULER=tcp://HOST:PORT on a Dask cluster), execute the notebooks, write paper/"
	@echo "make test       - run the test suite"
	@echo "make test-fast  - the inner loop: no pipeline, subprocess, Dask tests, one case per kernel (~45 s; ~110 s in a fresh clone, numba compiling)"
	@echo "make bench      - run the benchmarks under benchmarks/"
	@echo "make setup      - only build the virtual environment (from requirements.lock)"
	@echo "make lock       - re-resolve requirements.lock from pyproject.toml (newest allowed versions)"
	@echo "make clean-data - delete generated datasets under data/ (keeps data/sample/)"

$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q -m "not slow and not subprocess and not cluster" --hypothesis-profile=fast

# QUICK=1: a small run into data/quick and paper/quick; SCHEDULER=tcp://HOST:PORT: on a Dask cluster;
# TIMELINE=FILE: one JSON line per task run (start, end, CPU, kernel and compile seconds)
FIGURES_FOLDERS = $(if $(QUICK),--quick --data data/quick --out paper/quick,--data data --out paper --readme README.md)
figures: $(STAMP)
	$(BIN)/replication figures $(FIGURES_FOLDERS) --notebooks notebooks --deviations paper/deviations.md $(if $(SCHEDULER),--scheduler $(SCHEDULER)) $(if $(TIMELINE),--timeline $(TIMELINE))

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_training.py
	$(BIN)/python benchmarks/bench_logging.py
	$(BIN)/python benchmarks/bench_replay.py
	$(BIN)/python benchmarks/bench_mobility.py

lock: $(STAMP)
	$(BIN)/python -m pip install --quiet uv
	$(BIN)/uv pip compile pyproject.toml --extra test --extra gym --extra sweep --generate-hashes \
	    --python-version 3.11 --python-platform x86_64-manylinux_2_28 --no-header --quiet \
	    -o requirements.lock

clean-data:
	find data -mindepth 1 -maxdepth 1 ! -name sample ! -name README.md -exec rm -rf {} +
