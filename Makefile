# One entry point for users and CI. Every target bootstraps .venv on first use.
# System packages (need root) are installed by .ci/run; `make deps` prints the apt-get line.

PYTHON  ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
BUILD   := build

# PlatformIO: by default a project-local core prepared by tools/pio_offline.py, so builds work
# without the PlatformIO registry (here, CI, air-gapped labs). `make PIO_ONLINE=1 ...` uses
# your normal PlatformIO core and the real registry, platforms and Unity instead.
export PIO_ONLINE  # tdcr itself builds the sim (tdcr sim start, tdcr flash) and must choose alike
ifeq ($(PIO_ONLINE),1)
PIO_ENV :=
PIO_PREP :=
else
PIO_ENV := PLATFORMIO_CORE_DIR=$(CURDIR)/.pio-core
PIO_PREP := $(VPY) tools/pio_offline.py
endif
PIO := $(PIO_ENV) $(VENV)/bin/pio

.PHONY: all venv deps demo test test-host test-firmware test-system test-fuzz firmware-size qemu-test bench fuzz protocol docs sim wheel ui-deps bytecode clean

all: test

$(STAMP): host/pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
	  { echo "make: Python >= 3.11 is needed (found $$($(PYTHON) --version))"; exit 1; }
	@$(PYTHON) -m venv $(VENV) || \
	  { echo "make: cannot create a virtual environment; run: apt-get install -y python3-venv"; exit 1; }
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -e 'host[dev]'
	@touch $@

venv: $(STAMP)

# The checkout's own modules compiled to bytecode, written even where PYTHONDONTWRITEBYTECODE is
# set (container images often set it): without it every `tdcr` process compiles its 70 modules
# again, 0.1 s of CPU each time and some 190 times in the system tests.
bytecode: $(STAMP)
	@$(VPY) -m compileall -q host/tdcr protocol

# Prints the one apt-get line for everything the firmware, QEMU and fuzz targets need.
deps:
	@$(PYTHON) tools/check_deps.py --print-apt

protocol: $(STAMP)
	$(VPY) protocol/generate.py --out $(BUILD)/mavlink

# docs/protocol.md's reference part is generated from the XML (a host test checks it is current).
docs: $(STAMP)
	$(VPY) protocol/make_docs.py

# three.js for `tdcr ui`, from the npm registry at the version package-lock.json pins, served
# by the dashboard itself (labs are often offline: the page never loads anything from a CDN).
UI_WEB   := host/tdcr/ui/web
UI_STAMP := $(UI_WEB)/node_modules/.installed

$(UI_STAMP): $(UI_WEB)/package.json $(UI_WEB)/package-lock.json
	@$(PYTHON) tools/check_deps.py --require ui
	npm ci --prefix $(UI_WEB) --no-audit --no-fund
	@touch $@

ui-deps: $(UI_STAMP)

# The seed's experiment on SITL (1-segment prototype, then the 2-segment design): see tools/demo.py.
demo: $(STAMP) sim bytecode
	$(VPY) tools/demo.py

TEST_STAGES := test-host test-firmware firmware-size qemu-test test-system test-fuzz

# Every stage in turn, then a table of how long each took.
test: $(STAMP)
	@MAKE="$(MAKE)" $(PYTHON) tools/run_stages.py $(TEST_STAGES)

# pytest workers (pytest-xdist), a test file each at a time, files in the order the suite's
# conftest gives (xdist's own reordering off). The system tests mostly wait on the sims' clocks
# (one at a time keeps 0.4 of a core busy, sims included): three at once took 327 s against 378 s
# for two beside a busy loop. The host tests fill both cores: three workers gain nothing on an
# idle machine (95 s against 91 s) but beside another job take a larger share (101 s against
# 122 s), as CI runners share their cores. 0: in turn.
TEST_WORKERS ?= 3
SYSTEM_TEST_WORKERS ?= 3
# QEMU tests: two emulators at once, a test at a time each, longest first (tests/qemu/conftest.py).
QEMU_TEST_WORKERS ?= 2
parallel = $(if $(filter 0,$(1)),,-n $(1) --dist loadfile --no-loadscope-reorder)

test-host: $(STAMP) protocol ui-deps bytecode
	$(VPY) -m pytest -q $(call parallel,$(TEST_WORKERS)) tests/host

test-firmware: $(STAMP) protocol
	@$(PYTHON) tools/check_deps.py --require firmware
	$(PIO_PREP)
	$(PIO) test -e native

# Release image budget: flash < 64 KiB, RAM < 16 KiB (6 actuators), no malloc/free/_sbrk linked.
firmware-size: $(STAMP) protocol
	@$(PYTHON) tools/check_deps.py --require arm
	$(PIO_PREP)
	$(PIO) run -s -e nucleo_f446re
	$(VPY) tools/check_size.py

# The stm32f4 image in qemu-system-arm (netduinoplus2), driven by the unchanged host tool.
qemu-test: $(STAMP) protocol bytecode
	@$(PYTHON) tools/check_deps.py --require arm
	@$(PYTHON) tools/check_deps.py --require qemu
	$(PIO_PREP)
	$(PIO) run -s -e qemu
	$(VPY) -m pytest -q $(if $(filter 0,$(QEMU_TEST_WORKERS)),,-n $(QEMU_TEST_WORKERS) --dist load --maxschedchunk 1) tests/qemu

# The host tool as a wheel in dist/, to install without the checkout (docs/install.md).
wheel: $(STAMP)
	$(VPY) -m pip wheel --no-deps -w dist host/

# The SITL firmware (one process per controller, started by `tdcr sim start`).
sim: $(STAMP) protocol
	$(PIO_PREP)
	$(PIO) run -s -e sim

# Includes the dashboard's tests in headless chromium (Debian's chromium and chromium-driver).
test-system: $(STAMP) sim ui-deps bytecode
	@$(PYTHON) tools/check_deps.py --require browser
	$(VPY) -m pytest -q $(call parallel,$(SYSTEM_TEST_WORKERS)) tests/system

# libFuzzer on the firmware's MAVLink parser and dispatcher; `make test` runs a short bounded pass.
FUZZ_SECONDS ?= 300
fuzz: $(STAMP) protocol
	@$(PYTHON) tools/check_deps.py --require fuzz
	tests/fuzz/run.sh $(FUZZ_SECONDS)

test-fuzz: $(STAMP) protocol
	@$(PYTHON) tools/check_deps.py --require fuzz
	tests/fuzz/run.sh 20

bench: $(STAMP) protocol sim ui-deps
	@$(PYTHON) tools/check_deps.py --require bench
	@$(PYTHON) tools/check_deps.py --require browser
	$(VPY) bench/run.py

clean:
	rm -rf $(BUILD) .pio host/build dist
