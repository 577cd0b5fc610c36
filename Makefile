# psmeid_ros: set-up and entry points. Every target sets up what it needs first.
#   make demo   set up, then run none / PMEID / PSMEID and compare them
#   make test   set up, then lint, type-check and run the whole test suite
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.psmeid-deps

.PHONY: setup demo test lint typecheck pytest clean bags bench

setup: $(STAMP)
	@bash tools/build_msgs.sh $(VENV)
	@bash tools/install_firmware_toolchain.sh
	@bash tools/install_test_client.sh

# (Re)install when pyproject.toml changes; a re-made venv rebuilds the messages too.
$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) (CPython 3.11)"; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "installing pinned dependencies into $(VENV) (first time: ~2 min)"
	@$(PY) -m pip install -q --disable-pip-version-check -e '.[ros,dev]' 2>&1 \
	  | grep -v "is ignored: it is neither a file nor a directory" || true
	@$(PY) -c "import numpy, scipy, rosbags, mcap, rclpy" 2>/dev/null \
	  || { echo "dependency install failed"; exit 1; }
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/psmeid demo --out results/demo

lint: setup
	$(VENV)/bin/ruff check psmeid_ros tests benchmarks
	$(VENV)/bin/ruff format --check psmeid_ros tests benchmarks

typecheck: setup
	$(VENV)/bin/mypy

pytest: setup
	$(PY) -m pytest -q

test: lint typecheck pytest

clean:
	rm -rf $(VENV) results .pytest_cache .mypy_cache .ruff_cache
