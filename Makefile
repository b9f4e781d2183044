# Two set-up-and-go commands: `make reproduce` and `make test` (see README.md).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PROFILE ?= default

.PHONY: reproduce test lint bench lab lock clean-venv

$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c requirements.lock -e ".[dev]"
	touch $(STAMP)

## Run the whole notebook chain with papermill at $(PROFILE) (default: `default`).
reproduce: $(STAMP)
	$(BIN)/python -m replicate.pipeline --profile $(PROFILE)

## ruff, then pytest (includes a smoke-profile papermill run).
test: $(STAMP) lint
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .

## Speed and memory measurements (medians, with a reference implementation in the same run).
bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

## JupyterLab on notebooks/.
lab: $(STAMP)
	$(BIN)/jupyter lab notebooks/

## Re-pin the full environment after changing pyproject.toml.
lock: $(STAMP)
	$(BIN)/python -m pip freeze --exclude-editable | sed 's/^torch==\(.*\)+cpu$$/torch==\1/' \
	  | { printf '%s\n' "# Full pinned environment (pip freeze of a working .venv on Python 3.11, CPU)." \
	      "# Used as a constraints file by the Makefile: pip install -c requirements.lock -e \".[dev]\"." \
	      "# Regenerate with \`make lock\` after changing pyproject.toml."; cat; } > requirements.lock.tmp
	mv requirements.lock.tmp requirements.lock

clean-venv:
	rm -rf $(VENV)
