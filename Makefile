# PhysChoreo Studio — setup, demo, tests, checks.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.physchoreo-installed
export TI_SKIP_VERSION_CHECK := ON
export HF_HUB_OFFLINE := 1
export TOKENIZERS_PARALLELISM := false

.PHONY: setup demo test test-all check clean-cache

setup: $(STAMP)

# Idempotent: the venv is created once; the install re-runs only when pyproject.toml changes.
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch is pinned exactly and installed first so nothing can pull a CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev,sweep,generate]'
	@touch $(STAMP)

demo: setup
	$(BIN)/physchoreo view --host 127.0.0.1 --port 8080

test: setup
	$(BIN)/python -m pytest -q

test-all: setup
	$(BIN)/python -m pytest -q -m ''

check: setup
	$(BIN)/ruff check app engine timeline tests
	$(BIN)/ruff format --check app engine timeline tests
	$(BIN)/mypy app engine timeline

clean-cache:
	rm -rf .cache
