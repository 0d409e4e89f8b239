# Thin wrappers around the tools. `make run` and `make test` set everything up
# themselves on a fresh clone (a virtual environment in .venv).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup derive check-generated test test-fast lint bench run golden clean embedded embedded-arm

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

test: $(STAMP)
	$(BIN)/python -m pytest

test-fast: $(STAMP)
	$(BIN)/python -m pytest -m "not slow"

lint: $(STAMP)
	$(BIN)/python -m compileall -q derive isp_codegen tests

# Rewrite the golden closed-loop runs of tests/golden/ (only after a deliberate change).
golden: $(STAMP)
	$(BIN)/python tests/golden_runs.py --refresh

bench: $(STAMP)
	$(BIN)/isp bench

# The standalone C of every controller, for a board (README, "On your board").
EMBEDDED_OUT ?= build/embedded
EMBEDDED_CONTROLLERS := afsmc pid smc

embedded: $(STAMP)
	mkdir -p $(EMBEDDED_OUT)
	for c in $(EMBEDDED_CONTROLLERS); do $(BIN)/isp embed --controller $$c --out $(EMBEDDED_OUT) || exit 1; done

# The main job: boat motion, 60 s, every controller; the table on stdout, the JSON,
# the table and the figures in out/.
run: $(STAMP)
	$(BIN)/isp derive --if-stale
	$(BIN)/isp compare --motion boat --duration 60 --out out --plots

clean:
	rm -rf $(VENV) out build *.egg-info
