# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# Each creates .venv and installs robolab (editable, with the test extras) if needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e '.[test]'
	@# An install made by an older robolab may leave an empty robolab/ in site-packages,
	@# which Python would take for the package itself.
	find $(VENV)/lib -mindepth 3 -maxdepth 3 -type d -name robolab -empty -delete
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/robolab demo

lint: $(STAMP)
	$(BIN)/ruff check .

test: lint
	$(BIN)/python -m pytest

bench: $(STAMP)
	for script in benchmarks/*.py; do $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache dist build
