# Two set-up commands for a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q

.PHONY: demo test bench clean

$(VENV)/.base: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -e .
	touch $@

$(VENV)/.dev: $(VENV)/.base
	$(PIP) install -e '.[dev]'
	touch $@

demo: $(VENV)/.base
	$(VENV)/bin/gearcm run configs/paper.toml --out runs/paper

test: $(VENV)/.dev
	$(PY) -m pytest -q

bench: $(VENV)/.dev
	$(PY) bench/simulate.py
	$(VENV)/bin/gearcm simulate configs/paper.toml --out runs/bench/paper
	$(PY) bench/features.py --paper runs/bench/paper
	$(PY) bench/pipeline.py
	$(PY) bench/impact_sweep.py
	$(PY) -m bench.fuzz --examples 1000

clean:
	rm -rf $(VENV) runs .pytest_cache
