# Two set-up-and-go commands: `make reproduce` and `make test` (see README.md).
# The Python that pyproject.toml's requires-python (>=3.11,<3.12) accepts: the first of these that
# is 3.11, or PYTHON=... when given (checked the same way).
PYTHON_NEEDED := 3.11
PYTHON_TRIED  := $(or $(PYTHON),python3.11 python3)
IS_NEEDED     := import sys; sys.exit(sys.version_info[:2] != (3, 11))
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PROFILE ?= default

.PHONY: reproduce study grip test test-avx2 lint bench lab lock clean-venv

# The stamp is written only when the install finished: a .venv without it (an install that failed
# or was interrupted), or whose python is not $(PYTHON_NEEDED), is removed and created again.
# --no-compile: Python compiles what it imports on first use; compiling every installed file was
# half of a fresh install (241 s with it, 119 s without, on the AMD EPYC; issue 40). That holds
# only where Python may write its bytecode: with PYTHONDONTWRITEBYTECODE set (as on the CI
# machines) nothing is ever cached and every process compiles what it imports again (import
# torch, scipy, pandas, matplotlib: 6.9 s with the cache, 21.6 s without; Ray's agents then miss
# their 30 s start-up window). The targets below run without it; __pycache__/ is git-ignored.
unexport PYTHONDONTWRITEBYTECODE
$(STAMP): pyproject.toml requirements.lock
	@if [ ! -f $(STAMP) ] || ! $(BIN)/python -c '$(IS_NEEDED)' 2>/dev/null; then \
	  python=; for p in $(PYTHON_TRIED); do \
	    if $$p -c '$(IS_NEEDED)' 2>/dev/null; then python=$$p; break; fi; done; \
	  if [ -z "$$python" ]; then \
	    echo "error: the project needs Python $(PYTHON_NEEDED) (pyproject.toml: requires-python" \
	      ">=3.11,<3.12); none of '$(PYTHON_TRIED)' is. Install Python $(PYTHON_NEEDED), or name" \
	      "one: make PYTHON=/path/to/python$(PYTHON_NEEDED)" >&2; exit 1; fi; \
	  echo "creating $(VENV) with $$python"; rm -rf $(VENV) && $$python -m venv $(VENV) || exit 1; \
	fi
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile \
	  -c requirements.lock -e ".[dev]"
	touch $(STAMP)

## Run the whole notebook chain with papermill at $(PROFILE) (default: `default`).
reproduce: $(STAMP)
	$(BIN)/python -m replicate.pipeline --profile $(PROFILE)

## The alpha_d study (780 walks, hours): its walks on Ray, on a local instance bound to 127.0.0.1,
## or on the cluster at ADDRESS=host:port; resumable. Then notebook 07 draws what is committed into
## figures/study/ (--force: its input is the committed table, which the pipeline's key does not
## cover); `make reproduce` draws it again into figures/default/ with the rest of the chain.
study: $(STAMP)
	$(BIN)/python -m replicate.study --profile study $(if $(ADDRESS),--address $(ADDRESS))
	$(BIN)/python -m replicate.pipeline --profile study --only 07 --force

## The grip study (issue 41, hours): its 585 walks (mu 0.3, 0.4, 0.8 on platform v3, flat-ground
## controls) and its J_e-grip survey (300 cells per foot, both engines) on Ray, locally on
## 127.0.0.1 or on the cluster at ADDRESS=host:port, each resumable and committed under
## figures/grip/; then notebook 08 draws them into figures/grip/ and README's grip block.
grip: $(STAMP)
	$(BIN)/python -m replicate.study --profile grip $(if $(ADDRESS),--address $(ADDRESS))
	$(BIN)/python -m replicate.contact --profile grip $(if $(ADDRESS),--address $(ADDRESS))
	$(BIN)/python -m replicate.pipeline --profile grip --only 08 --force

## pytest on every core (pytest-xdist; the smoke chain's tests share one run on one worker).
PYTEST := $(BIN)/python -m pytest -n auto --dist loadgroup

## ruff, then pytest (includes a smoke-profile papermill run).
test: $(STAMP) lint
	$(PYTEST)

## The suite on the AMD EPYC's code paths (AVX2: NumPy, OpenBLAS, ATen, MKL, oneDNN), on any CPU
## (docs/reliability.md, "Two CPUs"); run it before you stop whenever a test touches a walk.
test-avx2: $(STAMP) lint
	env $$($(BIN)/python -m replicate.cpu --env avx2) REPLICATE_CODE_PATHS=avx2 $(PYTEST)

lint: $(STAMP)
	$(BIN)/ruff check .

## Speed and memory measurements (medians, with a reference implementation in the same run).
bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

## JupyterLab on notebooks/ (with --allow-root when run as root, as in a container).
lab: $(STAMP)
	$(BIN)/jupyter lab $(if $(filter 0,$(shell id -u)),--allow-root) notebooks/

## Re-pin the full environment after changing pyproject.toml.
lock: $(STAMP)
	$(BIN)/python -m pip freeze --exclude-editable | sed 's/^torch==\(.*\)+cpu$$/torch==\1/' \
	  | { printf '%s\n' "# Full pinned environment (pip freeze of a working .venv on Python 3.11, CPU)." \
	      "# Used as a constraints file by the Makefile: pip install -c requirements.lock -e \".[dev]\"." \
	      "# Regenerate with \`make lock\` after changing pyproject.toml."; cat; } > requirements.lock.tmp
	mv requirements.lock.tmp requirements.lock

clean-venv:
	rm -rf $(VENV)
