# rtctl: two entry points on a fresh machine, each sets itself up in ./.venv
#   make demo   the main job (today: generate a few trajectories and print their statistics)
#   make test   lint + the whole test suite
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed-$(shell cat pyproject.toml | sha256sum | cut -c1-12)

.PHONY: demo test lint setup clean-venv

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# the CPU build of torch lies on disk; installing it first keeps pip off the CUDA build
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[all]'
	rm -f $(VENV)/.installed-*
	touch $@

demo: $(STAMP)
	$(BIN)/rtctl generate --n 20 --out runs/demo-data --workers 2 --seed 0 --shard-size 10
	$(BIN)/rtctl data info runs/demo-data

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check rtctl export hil tests benchmarks
	$(BIN)/mypy rtctl

test: $(STAMP) lint
	$(BIN)/python -m pytest -q

clean-venv:
	rm -rf $(VENV)
