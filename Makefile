# Two entry points (README "Quick start"): `make run` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
PRESET ?= quick
OUT    ?= runs/$(PRESET)

.PHONY: setup run test test-slow bench lint clean

# A quiet set-up: one line of progress; pip's full output goes to $(VENV)/setup.log (its tail shows on failure).
$(BIN)/codesign: pyproject.toml
	@echo "setting up $(VENV): codesign and its pinned dependencies (log: $(VENV)/setup.log) ..."
	@$(PYTHON) -m venv $(VENV)
	@start=$$(date +%s); \
	{ $(BIN)/pip install --upgrade pip && $(BIN)/pip install -e ".[dev]"; } > $(VENV)/setup.log 2>&1 \
		|| { tail -n 40 $(VENV)/setup.log; echo "set-up failed: see $(VENV)/setup.log"; exit 1; }; \
	echo "set up in $$(( $$(date +%s) - start )) s"
	@touch $(BIN)/codesign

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
