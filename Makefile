# The two commands: `make demo` and `make test`. Each creates .venv when missing.
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out
# pytest worker processes (pytest-xdist): CI has 2 cores; `make test TEST_WORKERS=0` runs in one.
TEST_WORKERS ?= 2

.PHONY: demo test test-slow lint typecheck bench vectors clean firmware firmware-test firmware-arm \
        firmware-if-cc

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[plot,dev,fast]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tilenet sim run --array 2x2 --object puck --start -130.5,130.5 --target 130.5,130.5 --out $(OUT)/sim
	$(BIN)/tilenet workspace --out $(OUT)/workspace

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy

test: lint typecheck firmware-if-cc
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS)

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) -m slow

bench: $(STAMP)
	@mkdir -p $(OUT)/bench
	for b in bench/*.py; do $(BIN)/python $$b --out $(OUT)/bench || exit 1; done

vectors: $(STAMP)
	$(BIN)/python -m firmware_proto.vectors.generate --update-doc docs/protocol.md

# The C tile core (firmware/): host tools and the array program, its C unit tests, and the
# Cortex-M7 cross-build (needs Debian's gcc-arm-none-eabi). The Python tests in
# tests/test_firmware_*.py build what they need and skip when no C compiler is present.
firmware:
	$(MAKE) -C firmware all

firmware-test: firmware
	$(MAKE) -C firmware test

firmware-arm:
	$(MAKE) -C firmware arm

# `make test` builds the C core and runs its unit tests when a C compiler is installed
# (the fuzz of 1 M inputs and the conformance suite over a pty against the C host build
# are in the slow suite); without one it says so and the Python suite runs alone.
CC ?= cc
firmware-if-cc:
	@if command -v $(CC) >/dev/null 2>&1; then \
	  $(MAKE) -s firmware-test; \
	else \
	  echo "firmware: no C compiler ('$(CC)') on PATH: C build and C unit tests skipped"; \
	fi

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
