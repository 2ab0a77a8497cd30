# Two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
export MPLBACKEND := Agg

.PHONY: run test lint bench evaluate clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[fast]'
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

run: $(VENV)/.installed
	$(VENV)/bin/formation run paper --out out/paper

test: $(VENV)/.installed-test
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m mypy
	$(PY) -m pytest -q

lint: $(VENV)/.installed-test
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m mypy

bench: $(VENV)/.installed
	$(PY) benchmarks/bench_paper.py

$(VENV)/.installed-sweep: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[sweep]'
	touch $@

# docs/evaluation.md: 10,000 random starts x 5 supervisors (about 5 min on 2 cores), then the report
evaluate: $(VENV)/.installed-sweep
	$(VENV)/bin/formation sweep examples/sweeps/paper-10k.toml --executor processes --out out/sweep-paper-10k
	$(VENV)/bin/formation report out/sweep-paper-10k

clean:
	rm -rf $(VENV) out build *.egg-info src/*.egg-info
