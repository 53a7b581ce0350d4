# rotorloss: `make demo`, `make test`, `make generate`, `make bench`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# Deterministic SymPy/CasADi output does not depend on it, but pin it anyway.
export PYTHONHASHSEED := 0

.PHONY: venv generate check-generated test demo bench study clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

venv: $(VENV)/.installed

generate: venv
	$(PY) -m derive.generate

check-generated: venv
	$(PY) -m derive.generate --check

test: venv
	$(PY) -m pytest -q

demo: venv
	$(VENV)/bin/rotorloss simulate --failed-rotor 2 --scenario outer --out out
	@echo "open out/overview.png first"

bench: venv
	$(PY) bench/bench_inner_law.py
	$(PY) bench/bench_simulator.py

study: venv
	$(PY) bench/crossover_study.py

clean:
	rm -rf out .pytest_cache build *.egg-info runtime/*.egg-info
