# Every target that needs the package installs it first (a fresh clone needs nothing else).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LAKE ?= lake
DATA_DIR ?= data/raw
DATASET ?=
TECHNIQUES ?=
export VPR_LAKE := $(LAKE)

.PHONY: install install-torch test test-spark test-parity browser lint ingest report bench contract clean

SPARK_STAMP := $(VENV)/.installed-spark

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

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
	$(BIN)/ruff check vpr_analytics tests bench
	$(BIN)/mypy vpr_analytics

ingest: $(STAMP)
	@test -n "$(DATASET)" || (echo "Error: set DATASET=NAME, e.g. make ingest DATASET=gardens" >&2; exit 2)
	$(BIN)/vpr --lake $(LAKE) ingest images --dataset $(DATASET) --data-dir $(DATA_DIR) $(if $(TECHNIQUES),--techniques $(TECHNIQUES),)

report: $(STAMP)
	@test -n "$(DATASET)" || (echo "Error: set DATASET=NAME, e.g. make report DATASET=gardens" >&2; exit 2)
	$(BIN)/vpr --lake $(LAKE) pipeline --dataset $(DATASET) --data-dir $(DATA_DIR) --out reports/$(DATASET).html $(if $(TECHNIQUES),--techniques $(TECHNIQUES),)

bench: $(STAMP)
	$(BIN)/python -m bench

contract: $(STAMP)
	../shared/contract/check

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
