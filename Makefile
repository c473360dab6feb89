# Two set-up commands for a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q
# pytest-xdist: one worker per core. --dist loadgroup hands out single tests, but keeps the
# tests marked xdist_group(name) together on one worker, in file order (tests/test_build.py);
# --no-loadscope-reorder keeps the collection order, where tests/conftest.py puts the two
# long resume tests first, one per worker.
PYTEST := $(PY) -m pytest -q -n auto --dist loadgroup --no-loadscope-reorder

.PHONY: demo test test-fast lint bench clean

$(VENV)/.base: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -e .
	touch $@

$(VENV)/.dev: $(VENV)/.base
	$(PIP) install -e '.[dev]'
	touch $@

demo: $(VENV)/.base
	$(VENV)/bin/gearcm run configs/paper.toml --out runs/paper

# every test
test: $(VENV)/.dev
	$(PYTEST)

# the unit tests: no slow, cli, resume, dask, postgres or chromium test (pyproject.toml markers)
test-fast: $(VENV)/.dev
	$(PYTEST) -m "not slow"

# ruff's lint and format checks on the whole tree, and mypy as [tool.mypy] says
lint: $(VENV)/.dev
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

bench: $(VENV)/.dev
	$(PY) bench/simulate.py
	$(VENV)/bin/gearcm simulate configs/paper.toml --out runs/bench/paper
	$(PY) bench/features.py --paper runs/bench/paper
	$(PY) bench/evaluate.py
	$(PY) bench/fleet.py
	$(PY) bench/pipeline.py
	$(PY) bench/impact_sweep.py
	$(PY) bench/order_tracking.py
	$(PY) -m bench.fuzz --examples 1000

clean:
	rm -rf $(VENV) runs .pytest_cache
