# The two commands of the README: `make study` and `make test`. Both create .venv on first use
# and install the project into it (editable, with the extras they need). A warm tree does not
# reinstall: the stamp file only goes stale when pyproject.toml changes.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-dev
OUT    ?= out/study

.PHONY: study test lint bench schema clean help

help:
	@echo "make study   run the chattering study (simulated time), report in $(OUT)/"
	@echo "make test    run the whole test suite (unit, netns and vcan tiers)"
	@echo "make lint    ruff check, ruff format --check, mypy --strict on package code"
	@echo "make bench   benchmarks, written to docs/BENCHMARKS.md"
	@echo "make schema  regenerate docs/schema/*.schema.json and docs/RESULTS.md's field tables"

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,plot,cluster]'
	@touch $(STAMP)

# The hot modules compiled with mypyc, outside the source tree (tools/native/compiled.py, the
# same list as its COMPILED_MODULES); rebuilt when one of them changes. A failed build leaves
# everything interpreted, and the loader never uses a build whose sources have changed since.
COMPILED_SRC := plant/vehicle.py plant/vehicle_fast.py vbus/frame_time.py vbus/event_loop.py \
	vbus/result.py ecu/node.py ecu/supervision.py ecu/status.py plant/node.py plant/sensors.py \
	plant/actuator.py plant/driver.py plant/hydraulics.py dbc/schedule.py dbc/e2e.py \
	dbc/frame.py dbc/message_codec.py
# The other sources of the core packages: the build compiles against their types, and the
# loader turns a build off when one of them changes, so they rebuild it too; and the DBC, from
# which the build generates the codec's per-message functions (dbc/specialise.py) to compile.
CORE_SRC := $(shell find dbc plant ecu vbus -name '*.py')
DBC_SRC  := dbc/brake.dbc
COMPILED := $(VENV)/.compiled

$(COMPILED): $(COMPILED_SRC) $(CORE_SRC) $(DBC_SRC) tools/native/compiled.py tools/native/loader.py | $(STAMP)
	-$(PY) -m tools.native.compiled
	@touch $(COMPILED)

study: $(STAMP) $(COMPILED)
	$(VENV)/bin/brake-study --out $(OUT)

test: $(STAMP) $(COMPILED)
	$(PY) -m pytest -m "not vcan"
	bash tests/vcan_tier.sh

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

bench: $(STAMP) $(COMPILED)
	$(VENV)/bin/brake-bench --out docs

schema: $(STAMP)
	$(PY) -m tests.helpers.results_docs

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
	-$(PY) -m tools.native.compiled --remove
	rm -f $(COMPILED)
