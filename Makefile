# mi_gems set-up: `make demo` (validation report) and `make test` (test suite).
# Both create or reuse .venv inside the repository and are idempotent.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.mi_gems-installed

.PHONY: all setup llvm demo test bench clean
all: test

llvm:
	@$(PYTHON) mi_gems/_llvm.py --ensure

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,dask]'
	@touch $(STAMP)

setup: llvm $(STAMP)

demo: setup
	$(VENV)/bin/mi-gems validate --quick

test: setup
	$(PY) -m pytest -q tests

bench: setup
	$(VENV)/bin/mi-gems bench

clean:
	rm -rf $(VENV) .mi_gems_cache report
