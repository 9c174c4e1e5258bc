# Quickstart targets; each works on a fresh machine with only Python 3.11.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO_OUT ?= demo_out

.PHONY: install test demo bench lint docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# torch is pinned and installed first: an unpinned torch pulls a multi-GB CUDA build.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[detector,sim,distributed,dev]"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check uncertain_objects detector sim_harness tests benchmarks
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q

# Confidence hulls of example objects, one closed-loop episode as a GIF, and a small
# noise-mode sweep (median boxes vs joint hulls, calibrated and under-reported noise)
# with its report and Pareto plot.
demo: $(STAMP)
	$(BIN)/uncertain-objects hull-demo --out $(DEMO_OUT)
	$(BIN)/uncertain-objects sim --perception detector --hull calibrated --p 0.95 \
		--episodes 2 --duration 15 --video --no-peers --seed 0 --out $(DEMO_OUT)/episode
	$(BIN)/uncertain-objects sim sweep --perception noise --hull median,joint --p 0.95 \
		--miscalibration 1,2 --episodes 5 --duration 20 --seed 0 --out $(DEMO_OUT)/sweep
	@echo "demo written to $(DEMO_OUT)/: hulls.png, episode/, sweep/report.md"

bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: $(STAMP)
	$(BIN)/ruff check uncertain_objects detector sim_harness tests benchmarks
	$(BIN)/lint-imports

# The API reference, generated from the docstrings (numpydoc), next to docs/design.md.
docs: $(STAMP)
	$(BIN)/pdoc --docformat numpy --output-directory docs/api uncertain_objects detector sim_harness
	@echo "API reference written to docs/api/index.html (design: docs/design.md)"

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache
