# Two commands do everything on a fresh machine: `make demo` and `make test`.
# pybullet 3.2.7 publishes Linux wheels for CPython 3.11 only (elsewhere pip compiles it from
# source: a C++ compiler and many minutes), so a python3.11 on PATH is preferred; PYTHON=... wins.
ifeq ($(origin PYTHON),undefined)
  ifneq ($(shell command -v python3.11 2>/dev/null),)
    PYTHON := python3.11
    PYTHON_WHY := pybullet 3.2.7 publishes Linux wheels for Python 3.11 only
  else
    PYTHON := python3
    PYTHON_WHY := no python3.11 on PATH, so pip may compile pybullet 3.2.7 from source: a C++ compiler and minutes
  endif
else
  PYTHON_WHY := PYTHON given
endif
# e.g. https://download.pytorch.org/whl/cpu: torch from that index first (the public index's
# Linux build pulls CUDA libraries, several GB); the pin of requirements.txt is kept
TORCH_INDEX ?=
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.petricell-installed

.PHONY: setup demo test lint bench bench-setup models report clean

setup: $(STAMP)

# Rebuilt only when the pins or the project metadata change, so `make test` stays fast.
$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || { echo "setup: creating $(VENV) with $(PYTHON) ($(PYTHON_WHY))" && \
	  $(PYTHON) -m venv $(VENV); }
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(if $(TORCH_INDEX),$(BIN)/python -m pip install --quiet --index-url $(TORCH_INDEX) \
	  "$$(grep '^torch==' requirements.txt)")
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
# cells use (threshold and DNN; the centering DNN reads the Mx/My moments, see docs/results.md);
# deterministic in the seeds. The orientation models learn from seed 002's 2000 samples: about 35
# minutes of collection per cell here (ORIENT_SAMPLES=240 for a quick set: 10 minutes, ~95 %).
ORIENT_SAMPLES ?= 2000
CENTER_SAMPLES ?= 100
# simulator + controller pairs per collection (cell collect --workers): one per core
WORKERS ?= $(shell nproc 2>/dev/null || echo 1)
models: setup
	@set -e; port=7460; for cell in pih_single_arm pih_dual_arm; do \
	  port=$$((port + 2)); \
	  $(BIN)/cell collect cells/$$cell.yaml --campaign seed002 --task orientation --seed 0 \
	    --samples $(ORIENT_SAMPLES) --out data/$$cell/orientation --endpoint tcp/127.0.0.1:$$port --workers $(WORKERS); \
	  $(BIN)/cell collect cells/$$cell.yaml --campaign seed002 --task centering --seed 0 \
	    --samples $(CENTER_SAMPLES) --out data/$$cell/centering --endpoint tcp/127.0.0.1:$$((port + 1)) --workers $(WORKERS); \
	  for task in orientation centering; do \
	    $(BIN)/cell train --model threshold --data data/$$cell/$$task --out models/$$cell/threshold_$$task > /dev/null; \
	    cp data/$$cell/$$task/manifest.json models/$$cell/threshold_$$task/data_manifest.json; \
	  done; \
	  case $$cell in pih_single_arm) s1=wrist; s2=fixture;; *) s1=peg_wrist; s2=hole_wrist;; esac; \
	  rm -rf models/$$cell/dnn_orientation models/$$cell/dnn_centering; \
	  $(BIN)/cell train --model dnn --data data/$$cell/orientation --out models/$$cell/dnn_orientation > /dev/null; \
	  cp data/$$cell/orientation/manifest.json models/$$cell/dnn_orientation/data_manifest.json; \
	  $(BIN)/cell train --model centering_dnn --data data/$$cell/centering --out models/$$cell/dnn_centering \
	    --param "features=[\"$$s1.mx\",\"$$s1.my\",\"$$s2.mx\",\"$$s2.my\"]" > /dev/null; \
	  cp data/$$cell/centering/manifest.json models/$$cell/dnn_centering/data_manifest.json; \
	done

# Seed 002's Tables 3, 4 and 6 on the sim, per cell and profile, then the learning experiments
# (seeds 001 and 000), seed 004's contact states and seed 003's Table IV -> docs/results.md and docs/results.json
# (experiments/report.py). Datasets go to data/report (cell collect, resumable: a re-run reuses
# them); Table 4 validates on each cell's `drifted` profile. The paper's scale by default, which
# takes hours here; smaller: make report REPORT_TRAIN=320 REPORT_CYCLES=24 REPORT_SPLITS=10 ...
REPORT_CELLS ?= pih_single_arm,pih_dual_arm
REPORT_TRAIN ?= 2000
REPORT_CENTERING ?= 400
REPORT_VALIDATION ?= 159,130,240,120,35
REPORT_CYCLES ?= 40
# A part of the report (e.g. REPORT_TABLES=6 after a change to the cells, or =learning), the
# others kept from data/report/results.json
REPORT_TABLES ?= 3,4,6,learning,seed004,seed000,seed003
REPORT_PROFILES ?= nominal,realistic
REPORT_SPLITS ?= 100
# seed 003: runs per model of Table IV (the paper's 10), and the primitive campaign's size
REPORT_SEED003_RUNS ?= 10
REPORT_DEMONSTRATORS ?= 10
REPORT_SEQUENCES ?= 3
report: bench-setup
	$(BIN)/python -m experiments.report --cells $(REPORT_CELLS) --profiles $(REPORT_PROFILES) \
	  --train-samples $(REPORT_TRAIN) --centering-samples $(REPORT_CENTERING) \
	  --validation-samples $(REPORT_VALIDATION) --cycles $(REPORT_CYCLES) --tables $(REPORT_TABLES) \
	  --seed004-splits $(REPORT_SPLITS) --seed003-runs $(REPORT_SEED003_RUNS) \
	  --primitive-demonstrators $(REPORT_DEMONSTRATORS) --primitive-sequences $(REPORT_SEQUENCES) \
	  --workers $(WORKERS) --json data/report/results.json --results-json docs/results.json --out docs/results.md

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build *.egg-info
