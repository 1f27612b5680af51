# Build / test entry points. `make setup` is idempotent and cheap when nothing
# changed: it (re)creates .venv only if missing, reinstalls requirements only
# when requirements.txt is newer than the last successful install, and always
# runs `colcon build` (a no-op build takes a few seconds and picks up every
# source change).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
.DEFAULT_GOAL := setup

ROOT   := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
PYTHON ?= python3
VENV   := $(ROOT)/.venv
WS     := $(ROOT)/ros2_ws
STAMP  := $(VENV)/.requirements.stamp
NODE_DIR   := $(ROOT)/tests/foxglove
NODE_STAMP := $(NODE_DIR)/node_modules/.npm-ci.stamp
# pip is noisy here (one "Location ... is ignored" warning per package from the
# machine's extra local indexes); -qq still prints errors.
PIP_FLAGS ?= -qq
# status-: no live status line; desktop_notification-: no notify2/dbus attempts.
# PYTHONDONTWRITEBYTECODE is dropped for colcon only: with it setuptools prints
# "byte-compiling is disabled" on stderr for every package.
COLCON_FLAGS ?= --event-handlers status- desktop_notification-
PYTEST_ARGS ?=
ACTIVATE := source $(WS)/activate.sh

.PHONY: setup build test demo bench clean

setup: $(STAMP) $(NODE_STAMP)
	@$(MAKE) --no-print-directory -f $(ROOT)/Makefile build

$(VENV)/bin/python:
	@echo "==> creating $(VENV)"
	@$(PYTHON) -m venv $(VENV)

$(STAMP): $(ROOT)/requirements.txt | $(VENV)/bin/python
	@echo "==> pip install -r requirements.txt"
	@$(VENV)/bin/python -m pip install $(PIP_FLAGS) -r $(ROOT)/requirements.txt
	@touch $@

# The readers the Foxglove apps use, pinned in tests/foxglove/package-lock.json, for
# tests/test_foxglove.py: `npm ci` into tests/foxglove/node_modules (git-ignored), again only
# when package.json or the lock file changed.
$(NODE_STAMP): $(NODE_DIR)/package.json $(NODE_DIR)/package-lock.json
	@command -v npm >/dev/null || { echo "make setup: npm not found; install Node.js >= 18 (node, npm): tests/test_foxglove.py decodes logs with Foxglove's readers" >&2; exit 1; }
	@echo "==> npm ci (tests/foxglove)"
	@cd $(NODE_DIR) && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error
	@touch $@

build:
	@test -x $(VENV)/bin/colcon || { echo "no $(VENV)/bin/colcon: run 'make setup'" >&2; exit 1; }
	@echo "==> colcon build ($(WS))"
	@cd $(WS) && env -u PYTHONDONTWRITEBYTECODE \
	    PATH="$(VENV)/bin:$$PATH" VIRTUAL_ENV="$(VENV)" \
	    $(VENV)/bin/colcon build $(COLCON_FLAGS) \
	    --build-base build --install-base install

# The tests that start no ROS node run on both cores; the ROS ones (marker `ros`) after them,
# two side by side, each in a ROS domain of its own (tests/conftest.py gives every xdist worker
# its own share of the domains). Their lock-step loops wait on acknowledgements, never on the
# clock, so a busy core slows them and changes no result. Both parts always run; the target
# fails if either did.
test: setup
	@$(ACTIVATE) && cd $(ROOT) && rc=0 && \
	{ pytest -q tests -m "not ros" -n 2 $(PYTEST_ARGS) || rc=$$?; } && \
	{ pytest -q tests -m ros -n 2 $(PYTEST_ARGS) || rc=$$?; } && exit $$rc

DEMO_SCENARIO ?= config/scenarios/demo_ramp_dynamic.yaml
DEMO_OUT ?= out/demo

demo: setup
	@$(ACTIVATE) && cd $(ROOT) && maglev tables && echo && \
	maglev run $(DEMO_SCENARIO) --out $(DEMO_OUT) --overwrite && echo && \
	maglev analyze $(DEMO_OUT)/recording --out $(DEMO_OUT)/report

bench: setup
	@$(ACTIVATE) && cd $(ROOT) && \
	shopt -s nullglob && benches=(scripts/bench_*.py) && \
	if [ $${#benches[@]} -eq 0 ]; then echo "no scripts/bench_*.py"; fi && \
	for b in "$${benches[@]}"; do echo "==> $$b"; python3 "$$b"; done

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
