# Two entry points (README "Quick start"): `make run` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
PRESET ?= quick
OUT    ?= runs/$(PRESET)

.PHONY: setup run publish test test-slow test-ui chromium bench lint clean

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

# copy a finished run's report into docs/results/PRESET/, stamped with the commit and the machine
# (TIME_LOG: the output of `/usr/bin/time -v make run`, for the wall time)
publish: setup
	$(BIN)/python scripts/publish_run.py $(OUT) docs/results/$(PRESET) $(if $(TIME_LOG),--time-log $(TIME_LOG))

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup chromium
	$(BIN)/python -m pytest -q -m slow

# the Prefect UI in a real browser (tests/test_ui_browser.py): `codesign ui`, a smoke run, headless Chromium
test-ui: setup chromium
	$(BIN)/python -m pytest -q -m slow tests/test_ui_browser.py

# Debian's chromium for the browser test; installed with apt-get when missing (root, or sudo when there is one)
chromium:
	@command -v chromium > /dev/null || { \
		echo "installing Debian's chromium (log: /tmp/codesign-chromium-apt.log) ..."; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		{ $$SUDO apt-get update && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y chromium; } \
			> /tmp/codesign-chromium-apt.log 2>&1 \
			|| { tail -n 20 /tmp/codesign-chromium-apt.log; echo "could not install chromium"; exit 1; }; }

bench: setup
	$(BIN)/python benchmarks/pareto_stage.py

lint: setup
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) .pytest_cache runs
