# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.petricell-installed

.PHONY: setup demo test lint bench bench-setup models report clean

setup: $(STAMP)

# Rebuilt only when the pins or the project metadata change, so `make test` stays fast.
$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

# The main job: 20 assembly cycles of the single-arm cell against the simulator, 4 mm errors
# in seed 002's 8 directions, with the JSON summary at the end.
demo: setup
	$(BIN)/cell run cells/pih_single_arm.yaml --cycles 20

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

# Recollect the datasets (cell collect, seed 002's protocol) and retrain the models the shipped
# cells use; deterministic in the seeds. About 10 minutes per cell on this machine.
ORIENT_SAMPLES ?= 240
CENTER_SAMPLES ?= 100
models: setup
	@set -e; port=7460; for cell in pih_single_arm pih_dual_arm; do \
	  port=$$((port + 2)); \
	  $(BIN)/cell collect cells/$$cell.yaml --campaign seed002 --task orientation --seed 0 \
	    --samples $(ORIENT_SAMPLES) --out data/$$cell/orientation --endpoint tcp/127.0.0.1:$$port; \
	  $(BIN)/cell collect cells/$$cell.yaml --campaign seed002 --task centering --seed 0 \
	    --samples $(CENTER_SAMPLES) --out data/$$cell/centering --endpoint tcp/127.0.0.1:$$((port + 1)); \
	  for task in orientation centering; do \
	    $(BIN)/cell train --model threshold --data data/$$cell/$$task --out models/$$cell/threshold_$$task > /dev/null; \
	    cp data/$$cell/$$task/manifest.json models/$$cell/threshold_$$task/data_manifest.json; \
	  done; \
	done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build *.egg-info
