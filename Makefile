# Two entry points on a fresh machine: `make demo` and `make test`. Each builds the virtual
# environment from pyproject.toml on first use: the demo's with the runtime and the `plots` extra
# only, the suite's with everything it needs.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.demo-installed
FUZZ_STAMP := $(VENV)/.fuzz-installed

.PHONY: demo test lint typecheck pytest bench soak fuzz clean firmware native

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	# MAVProxy, a real router the tests put between a ground station and the process. Headless
	# it needs none of its GUI dependencies (vtk, opencv: hundreds of MB), hence --no-deps.
	$(BIN)/python -m pip install --quiet --no-deps mavproxy==1.8.75 pynmeagps defusedxml
	# Debian's Chromium: a test opens the replay's review page in it (skipped when it is missing)
	command -v chromium >/dev/null || { command -v apt-get >/dev/null && \
		apt-get update -qq && apt-get install -y -qq chromium >/dev/null; } || \
		echo "chromium not installed: the review page's browser test will be skipped"
	touch $(STAMP)

# The demo runs the emulated board (the firmware core built with the machine's C compiler), the
# simulated vehicle, `payload-ctrl run` and a scripted ground station, and plots the run.
$(DEMO_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[plots]'
	touch $(DEMO_STAMP)

demo: $(DEMO_STAMP)
	$(BIN)/payload-ctrl demo --out demo-out

test: lint typecheck firmware pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy

pytest: $(STAMP)
	$(BIN)/python -m pytest -q -n 3 --dist loadgroup

# The STM32F042 firmware (firmware/README.md), cross-built with Debian's gcc-arm-none-eabi, which
# is installed first when missing. BAUD=1000000 for a 1 Mbit/s companion UART.
ARM_CC := arm-none-eabi-gcc
firmware:
	@command -v $(ARM_CC) >/dev/null 2>&1 || { \
		echo "$(ARM_CC) missing: installing Debian's gcc-arm-none-eabi"; \
		SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
		$$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q \
			--no-install-recommends gcc-arm-none-eabi binutils-arm-none-eabi; }
	$(MAKE) -C firmware $(if $(BAUD),BAUD=$(BAUD))

# The compiled copy `payload-ctrl replay` runs (payload_ctrl/tools/native.py: mypyc, into
# build/native; a minute or two): the same sources, about 1.8x faster through a replay. The
# replay bench builds it too when it is not the sources' build.
native: $(STAMP)
	$(BIN)/python -m payload_ctrl.tools.native

bench: $(STAMP)
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

# The long runs (minutes each): 10 min of load over the real processes, an hour of simulated
# flight with faults in accelerated time, 10 min of two arms and a hostile ground station on
# one network. Figures and verdicts in docs/reliability.md.
soak: $(STAMP)
	$(BIN)/python bench/soak_load.py
	$(BIN)/python bench/soak_flight.py
	$(BIN)/python bench/soak_network.py

$(FUZZ_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,fuzz]'
	touch $(FUZZ_STAMP)

# A million seeded-mutator inputs into each parser of outside bytes, then 200,000 from atheris
# (coverage-guided, slower), fixed seeds (about half an hour on 2 cores; not part of `make test`).
fuzz: $(FUZZ_STAMP)
	$(BIN)/python bench/fuzz_parsers.py --inputs 1000000 --atheris-inputs 200000

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache firmware/build build/native
