# Two entry points (README "Quick start"): `make run` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
PRESET ?= quick
OUT    ?= runs/$(PRESET)

.PHONY: setup run test test-slow bench lint clean

$(BIN)/codesign: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(BIN)/codesign

setup: $(BIN)/codesign

run: setup
	$(BIN)/codesign run --preset $(PRESET) --out $(OUT)

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

bench: setup
	$(BIN)/python benchmarks/pareto_stage.py

lint: setup
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) .pytest_cache runs
