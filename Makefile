# simglove: the two commands of the README.
#   make demo   set up (venv, package, GL libraries where missing) and run the demo
#   make test   set up and run the test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test setup gl lint bench clean

demo: setup
	$(BIN)/simglove demo

test: setup
	$(BIN)/python -m pytest -q

setup: gl $(STAMP)

gl:
	@bash scripts/ensure-gl.sh

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

lint: setup
	$(BIN)/ruff check .

bench: setup
	$(BIN)/python bench/run

clean:
	rm -rf $(VENV) build dist .pytest_cache .ruff_cache
