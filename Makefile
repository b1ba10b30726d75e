# Two commands set everything up on a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# Stamp files so that the install runs again only when pyproject.toml or setup.py (the
# package list) changes. setuptools warns on every editable install that folders of the
# working directory named like the package may take precedence in imports (here that folder
# is the package itself); its UserWarnings are silenced so that a new user sees the
# project's output, not the build's.
QUIET_BUILD := PYTHONWARNINGS=ignore::UserWarning
$(VENV)/.installed: pyproject.toml setup.py | $(BIN)/python
	$(QUIET_BUILD) $(BIN)/pip install -q -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml setup.py | $(BIN)/python
	$(QUIET_BUILD) $(BIN)/pip install -q -e '.[test]'
	touch $@ $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/ebvs demo

# The linter, the formatter's check and the type checker first (seconds), then the tests on
# every core (pytest-xdist), one by one to whichever worker is free, except that the tests of
# a file sharing a module-scoped fixture (the reproduce report, a batch) go to one worker, so
# that the fixture is built once (tests/conftest.py groups them: --dist loadgroup). The
# kernels run on CasADi's VM but for the tests marked compiled_c (tests/conftest.py); the
# workers share the kernel cache, where each compiled kernel is built once
# (jit.runtime.cache_lock) and loaded by the others, and so is each traced continuous
# kernel the VM runs (engines.codegen.flow_library.traced).
test: $(VENV)/.installed-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -n auto --dist loadgroup

# Speed figures, each also a ratio against the Machine Vision Toolbox's IBVS step measured in
# the same process: benchmarks/results.json and a table (a few minutes; --smoke for seconds).
bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/run.py --out benchmarks/results.json

clean:
	rm -rf $(VENV) build *.egg-info
