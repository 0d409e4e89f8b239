# Thin wrappers around the tools. `make run` and `make test` set everything up
# themselves on a fresh clone (a virtual environment in .venv).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup derive check-generated test test-fast lint bench run golden clean embedded embedded-arm mutation docs

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

derive: $(STAMP)
	$(BIN)/isp derive

check-generated: $(STAMP)
	$(BIN)/isp derive --check

# On every core (pytest-xdist), a test file's tests on one worker: the closed loops a
# file builds (CasADi graphs, compiled libraries) are built once per file, and the
# compile cache is shared safely (c_library: a lock per library, atomic renames).
# PYTEST_ARGS="-n 0" runs it in one process.
PYTEST_ARGS ?= -n auto --dist loadfile

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

test-fast: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS) -m "not slow"

# ruff, configured in pyproject.toml ([tool.ruff]); tests/test_lint.py keeps the suite under it.
lint: $(STAMP)
	$(BIN)/ruff check derive isp_codegen tests

# Rewrite the golden closed-loop runs of tests/golden/ (only after a deliberate change).
golden: $(STAMP)
	$(BIN)/python tests/golden_runs.py --refresh

# Mutation testing of the modules in pyproject.toml's [tool.isp-mutation] (cosmic-ray), niced:
# prints the kill rate and the surviving mutants, and writes build/mutation/report.txt.
# Not part of CI (a few tens of minutes on two cores). MUTATION_ARGS="--module PATH --sample N".
mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,mutation]'
	nice -n 19 $(BIN)/python tests/mutation_run.py $(MUTATION_ARGS)

# The documentation site (docs/, Sphinx with MyST and numpydoc) into build/docs: warnings are
# errors (-W, every one reported: --keep-going; -E: every page read afresh, so that none
# hides its warnings in the cache of an earlier build), every cross-reference must resolve (-n), and
# docs/check_links.py then checks every internal link and anchor of the built pages. The
# command-line reference and the tutorial pages are written at build time from the tool
# itself (docs/_ext/isp_docs.py; the tutorials run, a minute at most on a warm cache).
DOCS_OUT ?= build/docs

docs: $(STAMP)
	$(BIN)/python -m sphinx -E -W --keep-going -n -q -b html docs $(DOCS_OUT)
	$(BIN)/python docs/check_links.py $(DOCS_OUT)

bench: $(STAMP)
	$(BIN)/isp bench

# The standalone C of every controller, for a board (README, "On your board"), for the
# gimbal GIMBAL=NAME|FILE (default paper; defined with `run` below); EMBEDDED_CONFIG=FILE
# makes its gains, sample period and torque limit the defaults.
EMBEDDED_OUT ?= build/embedded
EMBEDDED_CONTROLLERS := afsmc pid smc
EMBEDDED_CONFIG ?=

embedded: $(STAMP)
	mkdir -p $(EMBEDDED_OUT)
	for c in $(EMBEDDED_CONTROLLERS); do $(BIN)/isp embed --controller $$c --gimbal $(GIMBAL) \
	  $(if $(EMBEDDED_CONFIG),--config $(EMBEDDED_CONFIG)) --out $(EMBEDDED_OUT) || exit 1; done

# Each controller for a Cortex-M4F in single precision (needs arm-none-eabi-gcc, Debian's
# gcc-arm-none-eabi; nothing else does): the object's code (text) and data sizes, its stack
# use, and a bare image with newlib's libm beside the same image without the controller.
ARM_CC   ?= arm-none-eabi-gcc
ARM_SIZE ?= arm-none-eabi-size
ARM_OUT  := $(EMBEDDED_OUT)/cortex-m4f
ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os -DISP_REAL_FLOAT \
             -std=c99 -Wall -Wextra -Werror -pedantic -ffunction-sections -fdata-sections

embedded-arm: embedded
	@command -v $(ARM_CC) >/dev/null 2>&1 || { echo "make embedded-arm: $(ARM_CC) not found (Debian: apt-get install gcc-arm-none-eabi)" >&2; exit 1; }
	mkdir -p $(ARM_OUT)
	$(ARM_CC) $(ARM_FLAGS) tests/c/board_image.c --specs=nosys.specs -Wl,--gc-sections -o $(ARM_OUT)/no_controller.elf
	for c in $(EMBEDDED_CONTROLLERS); do \
	  $(ARM_CC) $(ARM_FLAGS) -fstack-usage -c $(EMBEDDED_OUT)/isp_$$c.c -o $(ARM_OUT)/isp_$$c.o || exit 1; \
	  $(ARM_CC) $(ARM_FLAGS) -I$(EMBEDDED_OUT) -DISP_CTRL=$$c '-DISP_HEADER="isp_'$$c'.h"' \
	    -DISP_N_JOINTS=ISP_$$(echo $$c | tr a-z A-Z)_N_JOINTS tests/c/board_image.c \
	    $(ARM_OUT)/isp_$$c.o --specs=nosys.specs -Wl,--gc-sections -lm -o $(ARM_OUT)/isp_$$c.elf || exit 1; \
	done
	@echo "Cortex-M4F, single precision, -Os: the controller objects (text = code, data + bss = RAM)"
	@$(ARM_SIZE) $(ARM_OUT)/isp_*.o
	@echo "Bare images with newlib's libm (the difference to no_controller.elf is what a firmware adds)"
	@$(ARM_SIZE) $(ARM_OUT)/no_controller.elf $(ARM_OUT)/isp_*.elf
	@echo "Stack per function [bytes]"
	@cat $(ARM_OUT)/isp_*.su

# The main job: boat motion, 60 s, every controller; the table on stdout, the JSON,
# the table and the figures in out/; then the disturbance-rejection sweep
# (out/isolation.json, out/isolation.png). GIMBAL=NAME|FILE flies another gimbal (both
# steps); on the paper's, its imbalanced twin is flown beside it (BESIDE=, empty, leaves
# it out). The paper's is isolation's default: --gimbal is passed for any other.
GIMBAL ?= paper
BESIDE ?= $(if $(filter paper,$(GIMBAL)),paper-imbalanced,)

run: $(STAMP)
	$(BIN)/isp derive --if-stale
	$(BIN)/isp compare --gimbal $(GIMBAL) --motion boat --duration 60 --out out --plots \
	  $(if $(BESIDE),--beside $(BESIDE))
	$(BIN)/isp isolation --gimbal $(GIMBAL) --out out

clean:
	rm -rf $(VENV) out build *.egg-info
