# Two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
export MPLBACKEND := Agg
# pytest processes for `make test` (pytest-xdist): one per core; TEST_WORKERS=0 runs in this process.
TEST_WORKERS ?= auto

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
	$(PY) -m pytest -q -n $(TEST_WORKERS)

lint: $(VENV)/.installed-test
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m mypy

bench: $(VENV)/.installed
	$(PY) benchmarks/bench_paper.py

$(VENV)/.installed-sweep: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[sweep]'
	touch $@

# docs/evaluation.md, every table: the sweeps of examples/sweeps/ (cheapest first after
# paper-10k), each followed by its report in out/sweep-NAME, then the 10,000-start
# between-steps check of the one-step filter (about 2 hours in all on 2 cores: docs/evaluation.md).

evaluate: $(VENV)/.installed-sweep
	$(VENV)/bin/formation sweep examples/sweeps/paper-10k.toml --backend auto --executor processes --out out/sweep-paper-10k
	$(VENV)/bin/formation report out/sweep-paper-10k
	$(VENV)/bin/formation sweep examples/sweeps/paper-10k-tuned-comparators.toml --backend auto --executor processes --out out/sweep-paper-10k-tuned-comparators
	$(VENV)/bin/formation report out/sweep-paper-10k-tuned-comparators
	$(VENV)/bin/formation sweep examples/sweeps/paper-varied.toml --backend auto --executor processes --out out/sweep-paper-varied
	$(VENV)/bin/formation report out/sweep-paper-varied
	$(VENV)/bin/formation sweep examples/sweeps/wedge5.toml --backend auto --executor processes --out out/sweep-wedge5
	$(VENV)/bin/formation report out/sweep-wedge5
	$(VENV)/bin/formation sweep examples/sweeps/wedge5-120.toml --backend auto --executor processes --out out/sweep-wedge5-120
	$(VENV)/bin/formation report out/sweep-wedge5-120
	$(VENV)/bin/formation sweep examples/sweeps/paper-limits.toml --backend auto --executor processes --out out/sweep-paper-limits
	$(VENV)/bin/formation report out/sweep-paper-limits
	$(VENV)/bin/formation sweep examples/sweeps/ten.toml --backend auto --executor processes --out out/sweep-ten
	$(VENV)/bin/formation report out/sweep-ten
	$(VENV)/bin/formation sweep examples/sweeps/paper-accel.toml --backend auto --executor processes --out out/sweep-paper-accel
	$(VENV)/bin/formation report out/sweep-paper-accel
	mkdir -p out && $(PY) benchmarks/safety_filter.py --trials 10000 --between 10 | tee out/safety-filter-10k.md

clean:
	rm -rf $(VENV) out build *.egg-info src/*.egg-info
