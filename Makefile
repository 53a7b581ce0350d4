# rotorloss: `make demo`, `make test`, `make generate`, `make bench`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# Deterministic SymPy/CasADi output does not depend on it, but pin it anyway.
export PYTHONHASHSEED := 0

.PHONY: venv generate check-generated test demo bench bench-embedded study mutation clean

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
	$(VENV)/bin/rotorloss simulate --failed-rotor 2 --scenario failure --out out --force
	@echo "open out/overview.png first"

bench: venv
	$(PY) bench/bench_inner_law.py
	$(PY) bench/bench_simulator.py
	$(PY) bench/integration_study.py
	$(PY) bench/bench_campaign.py
	$(PY) bench/bench_cli.py

bench-embedded: venv   # Cortex-M4 size, RAM and instruction counts under QEMU (a few minutes)
	$(PY) bench/bench_embedded.py

MUTATION_ARGS ?= --max-per-file 15 --sanitize
mutation: venv   # planted bugs the suite must kill (long; not part of CI): docs/testing.md
	$(PY) bench/mutation.py $(MUTATION_ARGS)

study: venv
	$(PY) bench/crossover_study.py

clean:
	rm -rf out .pytest_cache build *.egg-info runtime/*.egg-info
