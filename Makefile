# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# Each creates .venv and installs robolab (editable, with the test extras) if needed;
# so does `make docs`, which builds the documentation site into docs/_build/html.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench results docs clean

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

# Warnings are errors: a docstring that does not parse, or an env page that disagrees with its
# env, fails the build (every problem listed, then a non-zero exit).
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html

# Every benchmark script (the _*.py beside them are their helpers; report_screenshot.py
# photographs a report page named on its command line); each appends its JSON lines to
# benchmarks/results/<script>.jsonl.
bench: $(STAMP)
	for script in benchmarks/[!_]*.py; do \
		case $$script in */report_screenshot.py) continue;; esac; \
		$(BIN)/python $$script || exit 1; \
	done

# The results tables of docs/_results/ and the README's headline block, from the JSON lines the
# benchmarks appended to benchmarks/results/ (tests/test_results.py fails when they differ).
results: $(STAMP)
	$(BIN)/python benchmarks/_tables.py

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache dist build
	rm -rf docs/_build docs/envs docs/api docs/commands.md
