# rtctl: two entry points on a fresh machine, each sets itself up in ./.venv
#   make demo   the main job: one HIL round in RT mode on the shipped model, over the virtual CAN bus
#   make test   lint + the whole test suite
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed-$(shell cat pyproject.toml constraints.txt | sha256sum | cut -c1-12)

.PHONY: demo test lint setup browser clean-venv

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# the CPU build of torch lies on disk; installing it first keeps pip off the CUDA build
	$(BIN)/python -m pip install -q torch==2.13.0
	# the rest at the versions the tests were pinned under (constraints.txt)
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[all]'
	rm -f $(VENV)/.installed-*
	touch $@

# the live view's browser tests drive Debian's Chromium: the test set-up installs it where it may
# (root and apt-get), saying so; elsewhere those tests skip with the reason. The demo needs none.
browser:
	@test -x /usr/bin/chromium -a -x /usr/bin/chromedriver || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
		echo "make test: installing Debian's chromium and chromium-driver (apt-get) for the browser tests" && \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; } || \
		echo "note: no Chromium (needs root and apt-get); the browser tests will skip"

demo: $(STAMP)
	$(BIN)/python -m hil.run --mode rt --model rt-operators --rounds 1 --seed 0 \
		--out runs/demo/hil_rt.json --figure runs/demo/hil_rt.png --compare-teleop

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check rtctl export hil datagen studies tests benchmarks examples
	$(BIN)/mypy rtctl

# two xdist workers, the serial tests alone (pyproject's addopts, tests/conftest.py); the closing
# line is the wall time ("N passed in X s"), after the 15 slowest set-ups, calls and tear-downs
test: $(STAMP) browser lint
	$(BIN)/python -m pytest -q --durations=15

clean-venv:
	rm -rf $(VENV)
