# PhysChoreo Studio — setup, demo, tests, checks.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.physchoreo-installed
export TI_SKIP_VERSION_CHECK := ON
export HF_HUB_OFFLINE := 1
export TOKENIZERS_PARALLELISM := false

.PHONY: setup browser demo test test-all check clean-cache

# Everything `make test` needs: the venv with the project, and Debian's Chromium for the
# end-to-end viewer test (tests/app/test_viewer_e2e.py drives /usr/bin/chromium).
setup: $(STAMP) browser

# Idempotent: the venv is created once; the install re-runs only when pyproject.toml changes.
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch is pinned exactly and installed first so nothing can pull a CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev,sweep,generate]'
	@touch $(STAMP)

# Installs Chromium with apt-get when it is missing and we are root; otherwise says how, and the
# end-to-end test is skipped. PHYSCHOREO_REQUIRE_BROWSER=1 (set by .ci/run) makes a missing
# browser an error instead.
browser:
	@if [ -x /usr/bin/chromium ]; then \
	  :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing chromium (apt-get) for the end-to-end viewer test"; \
	  DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium fonts-dejavu-core >/dev/null || \
	  { echo "apt-get could not install chromium: the end-to-end viewer test will be skipped" >&2; \
	    [ -z "$$PHYSCHOREO_REQUIRE_BROWSER" ]; }; \
	else \
	  echo "note: /usr/bin/chromium is missing, so the end-to-end viewer test will be skipped;" >&2; \
	  echo "      install it with: sudo apt-get install chromium fonts-dejavu-core" >&2; \
	  [ -z "$$PHYSCHOREO_REQUIRE_BROWSER" ]; \
	fi

demo: $(STAMP)
	$(BIN)/physchoreo view --host 127.0.0.1 --port 8080

test: setup
	$(BIN)/python -m pytest -q

test-all: setup
	$(BIN)/python -m pytest -q -m ''

check: $(STAMP)
	$(BIN)/ruff check app engine timeline tests docs/examples
	$(BIN)/ruff format --check app engine timeline tests docs/examples
	$(BIN)/mypy app engine timeline

clean-cache:
	rm -rf .cache
