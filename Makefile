# Every target that needs the package installs it first (a fresh clone needs nothing else).
# `make report` / `make ingest` install the runtime dependencies only; `make test`, `make lint`
# and `make bench` (and `make install`, the full development install) add the test extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
RUNTIME_STAMP := $(VENV)/.installed-runtime
STAMP := $(VENV)/.installed
LAKE ?= lake
DATA_DIR ?= data/raw
DATASET ?=
TECHNIQUES ?=
REINGEST ?=
export VPR_LAKE := $(LAKE)

.PHONY: install install-runtime install-torch test test-spark test-parity browser lint ingest report bench contract \
	wheel-smoke sample clean

SPARK_STAMP := $(VENV)/.installed-spark

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# the package (editable) and its runtime dependencies: what `make report` and `make ingest` need
$(RUNTIME_STAMP): pyproject.toml setup.py | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $(RUNTIME_STAMP)

# the full development install: runtime plus the test extras (pytest, sklearn, pref_voting, ruff, mypy ...)
$(STAMP): pyproject.toml setup.py | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(RUNTIME_STAMP) $(STAMP)

install: $(STAMP)

install-runtime: $(RUNTIME_STAMP)

# PyTorch for the alexnet_conv3 extractor (the `torch` extra): the CPU build pinned in pyproject
install-torch: $(STAMP)
	$(BIN)/python -m pip install --quiet 'torch==2.13.0'

$(SPARK_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,spark]'
	touch $(SPARK_STAMP)

# the report's browser test needs Debian's chromium; without it (no root, no apt) that test skips
browser:
	@command -v chromium >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) || echo "chromium not installed: the browser test will skip"

test: $(STAMP) browser
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "not spark"

# the parity suite: every statistic and analysis on DuckDB and on Spark (installs the spark extra; Java 17)
test-parity: $(SPARK_STAMP)
	$(BIN)/python -m pytest -q -m spark

# the whole suite on DuckDB, then the parity suite
test-spark: test test-parity

lint: $(STAMP)
	$(BIN)/ruff check vpr_analytics tests bench tools setup.py
	$(BIN)/mypy vpr_analytics

# no DATASET: the embedded sample (VPR-Bench's Corridor, 10 techniques; offline)
ingest: $(RUNTIME_STAMP)
ifeq ($(DATASET),)
	$(BIN)/vpr --lake $(LAKE) ingest sample
else
	$(BIN)/vpr --lake $(LAKE) ingest images --dataset $(DATASET) --data-dir $(DATA_DIR) $(if $(TECHNIQUES),--techniques $(TECHNIQUES),)
endif

# no DATASET: the embedded sample -> reports/corridor.html, offline; REINGEST=1 replaces what the lake holds
report: $(RUNTIME_STAMP)
ifeq ($(DATASET),)
	$(BIN)/vpr --lake $(LAKE) pipeline --sample --out reports/corridor.html $(if $(TECHNIQUES),--techniques $(TECHNIQUES),) $(if $(REINGEST),--reingest,)
else
	$(BIN)/vpr --lake $(LAKE) pipeline --dataset $(DATASET) --data-dir $(DATA_DIR) --out reports/$(DATASET).html $(if $(TECHNIQUES),--techniques $(TECHNIQUES),) $(if $(REINGEST),--reingest,)
endif

bench: $(STAMP)
	$(BIN)/python -m bench

contract: $(STAMP)
	../shared/contract/check

# build the wheel, install it (no extras, not editable) in a fresh venv outside the checkout, run vpr there
wheel-smoke:
	PYTHON=$(PYTHON) .ci/wheel-smoke

# rebuild the embedded sample from a VPR-Bench tree (default ../shared/datasets/vpr-bench)
sample: $(RUNTIME_STAMP)
	$(BIN)/python tools/build_sample.py $(if $(VPRBENCH),--vprbench $(VPRBENCH),)

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
