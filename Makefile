# trusstouch: `make demo` and `make test` work on a fresh machine with Python 3.11.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
ENV_STAMP := $(VENV)/.deps-installed
LINK_STAMP := $(VENV)/.package-linked
PACKAGES := cli skills sim designer bt drivers reports jobs studies
SOURCES := $(wildcard $(addsuffix /*.py,$(PACKAGES)))
DEMO_DIR ?= demo-output

.PHONY: env demo test test-fast lint typecheck browser bench clean

env: $(LINK_STAMP)

# Dependencies, pinned by constraints.txt so that a seed reproduces a dataset exactly.
$(ENV_STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]' \
		--config-settings editable_mode=strict
	touch $@

# The root folders are mapped to trusstouch.* through a tree of links (strict editable
# mode, which mypy can follow); relink when a source file changes or a folder gains or
# loses one.
$(LINK_STAMP): $(ENV_STAMP) $(SOURCES) $(PACKAGES)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e . \
		--config-settings editable_mode=strict
	touch $@

demo: env
	$(BIN)/python -m trusstouch.cli.demo --out-dir $(DEMO_DIR)

lint: env
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

typecheck: env
	$(BIN)/mypy $(addprefix -p trusstouch.,$(PACKAGES))

# The monitor's tests drive Debian's Chromium and ChromeDriver: installed when missing
# (apt, as root: CI runs so).
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq --no-install-recommends chromium chromium-driver)

test: lint typecheck browser
	$(BIN)/python -m pytest

# Everything but the end-to-end tests marked slow (whole missions, subprocess nodes, MAVProxy).
test-fast: lint typecheck browser
	$(BIN)/python -m pytest -m "not slow"

bench: env
	$(BIN)/python bench/bench_sim.py
	$(BIN)/python bench/bench_inference.py
	$(BIN)/python bench/bench_recognition.py
	$(BIN)/python bench/bench_zenoh.py
	$(BIN)/python bench/bench_climb.py
	$(BIN)/python bench/bench_planners.py
	$(BIN)/python bench/bench_missions.py --out bench-missions
	$(BIN)/python bench/bench_tower_reach.py
	$(BIN)/python bench/bench_designer.py
	$(BIN)/python bench/bench_tolerance.py
	$(BIN)/python bench/bench_monitor.py

clean:
	rm -rf $(VENV) build *.egg-info $(DEMO_DIR) bench-missions test-artifacts
