# The two commands of the README: `make run` and `make test`. Each sets up what it needs:
# a virtualenv in .venv with the package (editable) and its dev tools, rebuilt when
# pyproject.toml changes. Only Python 3.11 and make are assumed on the machine.
#
#   make run        set up, then start the service on the simulator: http://127.0.0.1:8000/
#   make test       set up, then every check: ruff, mypy, vitest, the firmware build (ARM image and
#                   its size, host build), pytest (fails if no test ran), the database tests on
#                   SQLite and on a throwaway PostgreSQL server
#   make firmware   the STM32 firmware (device/firmware, docs/FIRMWARE.md): the ARM image with
#                   Debian's gcc-arm-none-eabi (installed if missing) and its size; the host build
#   make setup | ui | lint | typecheck | unit | bench | clean | help
#
# Another interpreter: make PYTHON=/path/to/python3.11 test

# python3.11 if it is on PATH, else python3 (checked to be 3.11 before the venv is made).
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3 2>/dev/null)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
PIP := $(BIN)/python -m pip --disable-pip-version-check
# What `make run` runs: the service on the simulator (http://127.0.0.1:8000/, data and its SQLite
# file in ~/.local/share/shieldcare). Another: make run RUN_ARGS="compare"
RUN_ARGS ?= serve
BENCHES := $(sort $(filter-out bench/__init__.py,$(wildcard bench/*.py)))

.DEFAULT_GOAL := help
.PHONY: help run test setup ui ui-unit chromium firmware lint typecheck unit bench clean

help:
	@sed -n 's/^#   //p' Makefile

# The interpreter must be 3.11 (pyproject: >=3.11,<3.12); so must an existing venv's.
# A venv whose creation fails is removed, so the next run starts clean.
$(STAMP): pyproject.toml
	@if [ -z "$(PYTHON)" ]; then \
	  echo "error: no python3.11 or python3 on PATH. Install Python 3.11, or run: make PYTHON=/path/to/python3.11 $(MAKECMDGOALS)" >&2; \
	  exit 1; \
	fi
	@if ! command -v "$(PYTHON)" >/dev/null 2>&1; then \
	  echo "error: $(PYTHON) not found. Install Python 3.11, or run: make PYTHON=/path/to/python3.11 $(MAKECMDGOALS)" >&2; \
	  exit 1; \
	fi
	@if ! "$(PYTHON)" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then \
	  echo "error: ShieldCare needs Python 3.11, but $(PYTHON) is: $$("$(PYTHON)" --version 2>&1)." >&2; \
	  echo "       Install python3.11, or run: make PYTHON=/path/to/python3.11 $(MAKECMDGOALS)" >&2; \
	  exit 1; \
	fi
	@if [ -x $(BIN)/python ] && ! $(BIN)/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then \
	  echo "error: $(VENV) was made with another Python ($$($(BIN)/python --version 2>&1)). Run: make clean" >&2; \
	  exit 1; \
	fi
	@if [ ! -x $(BIN)/python ]; then \
	  echo "Creating $(VENV) with $$("$(PYTHON)" --version 2>&1) ($(PYTHON))"; \
	  "$(PYTHON)" -m venv --clear $(VENV) || { \
	    rm -rf $(VENV); \
	    echo "error: '$(PYTHON) -m venv' failed. On Debian/Ubuntu: apt-get install python3.11-venv" >&2; \
	    exit 1; }; \
	fi
	@echo "Installing shieldcare and its dev tools into $(VENV) (quiet; takes a minute the first time)"
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e '.[dev]'
	@touch $(STAMP)

setup: $(STAMP)

# The caregiver UI (frontend/, docs/UI.md): `npm ci` when package.json or the lock changes,
# `npm run build` (tsc, then vite into frontend/dist) when a source changes. Needs Node.js and npm.
UI_DEPS := frontend/node_modules/.ci-stamp
UI_BUILD := frontend/dist/index.html
UI_SOURCES := $(shell find frontend/src -type f 2>/dev/null) frontend/index.html \
  frontend/vite.config.ts frontend/tsconfig.json
# The browser tests drive Debian's Chromium (never a downloaded browser).
CHROMIUM := /usr/bin/chromium
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

$(UI_DEPS): frontend/package.json frontend/package-lock.json
	@command -v npm >/dev/null 2>&1 || { \
	  echo "error: npm not found. Install Node.js 20 or newer with npm (Debian: apt-get install nodejs npm)" >&2; \
	  exit 1; }
	cd frontend && npm ci --no-audit --no-fund --loglevel=error
	@touch $(UI_DEPS)

$(UI_BUILD): $(UI_DEPS) $(UI_SOURCES)
	cd frontend && npm run --silent build
	@touch $(UI_BUILD)

ui: $(UI_BUILD)

# the UI's pure helpers (vitest)
ui-unit: $(UI_DEPS)
	cd frontend && npm test --silent

chromium:
	@if [ ! -x $(CHROMIUM) ]; then \
	  echo "Installing Debian's chromium for the browser tests (tests/ui)"; \
	  $(SUDO) apt-get update -q && $(SUDO) apt-get install -y -q chromium; \
	fi

# The STM32 firmware (device/firmware): the ARM image with Debian's gcc-arm-none-eabi (never a
# vendor toolchain download), its size printed; then the host build (system cc: the firmware's
# main loop on a pty, and the C unit tests that tests/firmware runs). Its vector generator needs
# only the standard library, so any python3 does.
ARM_GCC := arm-none-eabi-gcc
FIRMWARE := device/firmware

firmware:
	@if ! command -v $(ARM_GCC) >/dev/null 2>&1 || ! command -v cc >/dev/null 2>&1; then \
	  echo "Installing Debian's gcc-arm-none-eabi and gcc for the firmware (device/firmware)"; \
	  $(SUDO) apt-get update -q && $(SUDO) apt-get install -y -q gcc-arm-none-eabi gcc libc6-dev; \
	fi
	$(MAKE) --no-print-directory -C $(FIRMWARE) PYTHON="$(or $(PYTHON),python3)" arm host

run: $(STAMP) $(UI_BUILD)
	$(BIN)/shieldcare $(RUN_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

typecheck: $(STAMP)
	$(BIN)/mypy

# pytest exits 5 when it collects no test: make treats that as a failure, as it should.
# scripts/with-postgres installs (if missing) and starts a throwaway PostgreSQL server, so the
# database tests run on PostgreSQL as well as SQLite, and stops it afterwards.
# SHIELDCARE_REQUIRE_FIRMWARE turns the firmware tests' skip (no compiler) into a failure: the
# `firmware` prerequisite has installed the compilers.
unit: $(STAMP) $(UI_BUILD) chromium firmware
	SHIELDCARE_REQUIRE_FIRMWARE=1 scripts/with-postgres $(BIN)/pytest

test: lint typecheck ui-unit firmware unit

# Every bench/*.py script, one after the other; stops at the first that fails.
bench: $(STAMP) $(UI_BUILD) chromium
	@set -e; for f in $(BENCHES); do echo "== $$f"; $(BIN)/python "$$f"; done

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache .hypothesis *.egg-info build dist \
	  frontend/node_modules frontend/dist test-output device/firmware/build
