# dyngrid_ros: set-up, tests and the main job.
#   make setup   create .venv with everything pinned, the package editable
#   make test    the whole test suite (runs setup if needed)
#   make demo    the main job; writes into out/
#   make bench   print the speed figures

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: setup test test-fast demo bench lint clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-ros.txt setup.py package.xml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements-ros.txt -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

test-fast: $(STAMP)
	$(BIN)/python -m pytest -m 'not slow' $(PYTEST_ARGS)

demo: $(STAMP)
	$(BIN)/dyngrid demo --out out

bench: $(STAMP)
	$(BIN)/dyngrid bench

lint: $(STAMP)
	$(BIN)/python -m pytest test/test_flake8.py test/test_pep257.py

clean:
	rm -rf $(VENV) build install log out .pytest_cache .hypothesis *.egg-info
