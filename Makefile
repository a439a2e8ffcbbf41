# Every target creates the virtual environment when it is missing and installs cosim into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DURATION ?=

.PHONY: run test lint bench clean install

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	command -v Xvfb >/dev/null || (apt-get update -qq && apt-get install -y -qq xvfb >/dev/null) || echo 'make: could not install Xvfb (sumo-gui tests need it)'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/cosim run $(if $(DURATION),--duration $(DURATION),) --out runs/default --force

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check cosim tests benchmarks

# wall time per step of plain SUMO, cfm and dil (ratios measured in the same invocation);
# the per-stage benchmarks are benchmarks/bench_*.py and benchmarks/profile_step.py
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_modes.py --duration 900 --modes cfm,dil,dil+camp

clean:
	rm -rf $(VENV) runs build *.egg-info
