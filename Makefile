# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.petricell-installed

.PHONY: setup demo test lint bench bench-setup report clean

setup: $(STAMP)

# Rebuilt only when the pins or the project metadata change, so `make test` stays fast.
$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

demo: setup
	$(BIN)/cell --help

lint: setup
	$(BIN)/ruff check .

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

# The peers some benchmarks compare against (bench/requirements.txt); idempotent, and a
# failed install only makes those benchmarks skip their peers.
BENCH_STAMP := $(VENV)/.petricell-bench-installed
bench-setup: setup
	@test -f $(BENCH_STAMP) -a $(BENCH_STAMP) -nt bench/requirements.txt || \
	  { $(BIN)/python -m pip install --quiet -r bench/requirements.txt && touch $(BENCH_STAMP); } || \
	  echo "bench-setup: could not install bench/requirements.txt; benchmarks will skip those peers"

bench: setup bench-setup
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build *.egg-info
