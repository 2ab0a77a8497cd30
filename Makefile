# Two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
export MPLBACKEND := Agg
# A failing step of a pipe (`script | tee file`) fails the target.
SHELL := bash
.SHELLFLAGS := -o pipefail -ec
# pytest processes for `make test` (pytest-xdist): one per core; TEST_WORKERS=0 runs in this process.
TEST_WORKERS ?= auto

.PHONY: run test lint bench evaluate docs docs-data docs-tables clean

# What the README's tour uses: the compiled engine, Parquet for sweeps, MP4 animations.
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[fast,parquet,video]'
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

$(VENV)/.installed-docs: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[docs]'
	touch $@

# The docs site (mkdocs.yml): docs/*.md, README.md as the home page, the API reference from the docstrings and
# the tutorial (docs/tutorial.py), into site/; --strict fails on a broken link or picture.
docs: $(VENV)/.installed-docs
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

# The generated blocks of README.md and docs/*.md (benchmarks/docs_tables.py): rewritten from the data files
# of docs/data/ (seconds, nothing simulated); tests/test_docs_tables.py fails when one is out of date.
docs-tables: $(VENV)/.installed
	$(PY) benchmarks/docs_tables.py

# The cheap measurements behind the generated blocks (about 7 min of CPU, 20 min of wall time on shared cores:
# the paper run and its figures, the gain grid and search, random starts, the examples, the screenshots of the
# viewer: Debian's chromium, as .ci/run installs it), then the blocks.
docs-data: $(VENV)/.installed-test
	$(PY) benchmarks/paper_run.py --repeat 3 --json docs/data/paper-run.json
	$(PY) benchmarks/paper_gain_search.py --json docs/data/paper-gain-search.json
	$(PY) benchmarks/paper_gains.py --json docs/data/paper-gains.json
	$(PY) benchmarks/paper_gains.py --setting 0.5,0.25,0.3 --setting 0.45,0.22,0.3 --setting 0.6,0.25,0.3 --setting 0.5,0.25,0.25 --json docs/data/paper-gains-fast.json
	$(PY) benchmarks/random_starts.py --json docs/data/random-starts.json
	$(PY) benchmarks/random_starts.py --trials 200 --supervisors vr-only baseline proposed cbf orca orca:ref_responsibility=1 --recheck-dt 0.002 --json docs/data/random-starts-200.json
	$(PY) benchmarks/random_starts.py --trials 100 --seed 2 --supervisors cbf:L=0.5 cbf:L=0.5,margin=0.5 cbf cbf:margin=2 cbf:L=1.5,margin=1.5 cbf:gamma=0.3 cbf:gamma=3 cbf:L=0.5,gamma=5 cbf:L=0.5,gamma=20 cbf:class_k=cubic,gamma=1e-4 cbf:L=0.5,class_k=cubic,gamma=1e-5 cbf:L=0.5,class_k=cubic,gamma=1e-3 --json docs/data/cbf-settings.json
	$(PY) benchmarks/random_starts.py --trials 100 --seed 2 --supervisors orca:time_horizon=1 orca orca:time_horizon=5 orca:time_horizon=1,ref_responsibility=1 orca:ref_responsibility=1 orca:L=1 orca:L=1,radius=4.5 --json docs/data/orca-settings.json
	$(PY) benchmarks/examples_table.py --json docs/data/examples.json
	$(PY) benchmarks/passage_table.py --json docs/data/passage.json
	$(PY) benchmarks/backup_world.py --json docs/data/backup-world.json
	$(PY) benchmarks/uncertainty_table.py --trials 200 --json docs/data/uncertainty.json
	$(PY) benchmarks/robust_filter.py --spec paper-10k --trials 1000 --workers 2 --json docs/data/robust-filter-10k.json
	$(PY) benchmarks/robust_filter.py --trials 1000 --workers 2 --json docs/data/robust-filter.json
	$(PY) benchmarks/envs_random_policy.py --episodes 500 --json docs/data/envs.json
	$(PY) benchmarks/view_screenshot.py --json docs/data/view.json
	$(PY) benchmarks/docs_tables.py

# Every measurement the docs' tables come from (docs/evaluation.md, "How long each takes": about 5 hours
# on 2 cores in all, most of it the backup filter and the benchmarks of the safety filters): the built-in
# sweep specs (`formation scenarios` lists them; cheapest first after paper-10k), each followed by its report
# in out/sweep-NAME and its tables in docs/data/sweep-NAME.json; the benchmarks of docs/evaluation.md and docs/safety.md (their output
# in out/NAME.md); then docs-data, which rewrites the generated blocks.
evaluate: $(VENV)/.installed-test
	$(VENV)/bin/formation sweep paper-10k --backend auto --executor processes --out out/sweep-paper-10k
	$(VENV)/bin/formation report out/sweep-paper-10k
	$(PY) benchmarks/sweep_table.py out/sweep-paper-10k --figures evaluation --json docs/data/sweep-paper-10k.json
	$(VENV)/bin/formation sweep paper-10k-tuned-comparators --backend auto --executor processes --out out/sweep-paper-10k-tuned-comparators
	$(VENV)/bin/formation report out/sweep-paper-10k-tuned-comparators
	$(PY) benchmarks/sweep_table.py out/sweep-paper-10k-tuned-comparators --json docs/data/sweep-paper-10k-tuned-comparators.json
	$(VENV)/bin/formation sweep paper-varied --backend auto --executor processes --out out/sweep-paper-varied
	$(VENV)/bin/formation report out/sweep-paper-varied
	$(PY) benchmarks/sweep_table.py out/sweep-paper-varied --json docs/data/sweep-paper-varied.json
	$(VENV)/bin/formation sweep wedge5 --backend auto --executor processes --out out/sweep-wedge5
	$(VENV)/bin/formation report out/sweep-wedge5
	$(PY) benchmarks/sweep_table.py out/sweep-wedge5 --json docs/data/sweep-wedge5.json
	$(VENV)/bin/formation sweep wedge5-120 --backend auto --executor processes --out out/sweep-wedge5-120
	$(VENV)/bin/formation report out/sweep-wedge5-120
	$(PY) benchmarks/sweep_table.py out/sweep-wedge5-120 --json docs/data/sweep-wedge5-120.json
	$(VENV)/bin/formation sweep circles --backend auto --executor processes --out out/sweep-circles
	$(VENV)/bin/formation report out/sweep-circles
	$(PY) benchmarks/sweep_table.py out/sweep-circles --json docs/data/sweep-circles.json
	$(VENV)/bin/formation sweep city-block --backend auto --executor processes --out out/sweep-city-block
	$(VENV)/bin/formation report out/sweep-city-block
	$(PY) benchmarks/sweep_table.py out/sweep-city-block --json docs/data/sweep-city-block.json
	$(VENV)/bin/formation sweep corridor --backend auto --executor processes --out out/sweep-corridor
	$(VENV)/bin/formation report out/sweep-corridor
	$(PY) benchmarks/sweep_table.py out/sweep-corridor --json docs/data/sweep-corridor.json
	$(VENV)/bin/formation sweep examples/sweeps/corridor-limits.toml --backend auto --executor processes --out out/sweep-corridor-limits
	$(VENV)/bin/formation report out/sweep-corridor-limits
	$(PY) benchmarks/sweep_table.py out/sweep-corridor-limits --json docs/data/sweep-corridor-limits.json
	$(VENV)/bin/formation sweep field --backend auto --executor processes --out out/sweep-field
	$(VENV)/bin/formation report out/sweep-field
	$(PY) benchmarks/sweep_table.py out/sweep-field --json docs/data/sweep-field.json
	$(PY) benchmarks/field_outcomes.py out/sweep-field --json docs/data/field-outcomes.json
	$(VENV)/bin/formation sweep paper-limits --backend auto --executor processes --out out/sweep-paper-limits
	$(VENV)/bin/formation report out/sweep-paper-limits
	$(PY) benchmarks/sweep_table.py out/sweep-paper-limits --json docs/data/sweep-paper-limits.json
	$(VENV)/bin/formation sweep ten --backend auto --executor processes --out out/sweep-ten
	$(VENV)/bin/formation report out/sweep-ten
	$(PY) benchmarks/sweep_table.py out/sweep-ten --json docs/data/sweep-ten.json
	$(VENV)/bin/formation sweep platoon --backend auto --executor processes --out out/sweep-platoon
	$(VENV)/bin/formation report out/sweep-platoon
	$(PY) benchmarks/sweep_table.py out/sweep-platoon --json docs/data/sweep-platoon.json
	$(VENV)/bin/formation sweep paper-accel --backend auto --executor processes --out out/sweep-paper-accel
	$(VENV)/bin/formation report out/sweep-paper-accel
	$(PY) benchmarks/sweep_table.py out/sweep-paper-accel --json docs/data/sweep-paper-accel.json
	$(VENV)/bin/formation sweep paper-limits-120 --backend auto --executor processes --out out/sweep-paper-limits-120
	$(VENV)/bin/formation report out/sweep-paper-limits-120
	$(PY) benchmarks/sweep_table.py out/sweep-paper-limits-120 --json docs/data/sweep-paper-limits-120.json
	$(VENV)/bin/formation sweep paper-accel-120 --backend auto --executor processes --out out/sweep-paper-accel-120
	$(VENV)/bin/formation report out/sweep-paper-accel-120
	$(PY) benchmarks/sweep_table.py out/sweep-paper-accel-120 --json docs/data/sweep-paper-accel-120.json
	$(VENV)/bin/formation sweep paper-uncertainty --backend auto --executor processes --out out/sweep-paper-uncertainty
	$(VENV)/bin/formation report out/sweep-paper-uncertainty
	$(PY) benchmarks/sweep_table.py out/sweep-paper-uncertainty --figures uncertainty --json docs/data/sweep-paper-uncertainty.json
	$(VENV)/bin/formation sweep paper-limits-uncertainty --backend auto --executor processes --out out/sweep-paper-limits-uncertainty
	$(VENV)/bin/formation report out/sweep-paper-limits-uncertainty
	$(PY) benchmarks/sweep_table.py out/sweep-paper-limits-uncertainty --figures backup-uncertainty --json docs/data/sweep-paper-limits-uncertainty.json
	$(VENV)/bin/formation sweep paper-limits-predict --backend auto --executor processes --out out/sweep-paper-limits-predict
	$(VENV)/bin/formation report out/sweep-paper-limits-predict
	$(PY) benchmarks/sweep_table.py out/sweep-paper-limits-predict --json docs/data/sweep-paper-limits-predict.json
	$(VENV)/bin/formation sweep paper-range --backend auto --executor processes --out out/sweep-paper-range
	$(VENV)/bin/formation report out/sweep-paper-range
	$(PY) benchmarks/sweep_table.py out/sweep-paper-range --json docs/data/sweep-paper-range.json
	mkdir -p out
	$(VENV)/bin/formation sweep paper-10k --supervisors proposed+filter --backend auto --executor processes --out out/sweep-paper-10k-filter
	$(VENV)/bin/formation report out/sweep-paper-10k-filter
	$(PY) benchmarks/safety_filter.py --trials 10000 --dt 0.05 --supervisors proposed+filter --clear-below never | tee out/safety-filter-10k-dt0.05.md
	$(PY) benchmarks/safety_filter.py --trials 10000 --dt 0.1 --supervisors proposed+filter --clear-below never | tee out/safety-filter-10k-dt0.1.md
	$(PY) benchmarks/safety_filter.py --trials 300 --duration 60 --v-max 5 --omega-max 2 --clear-below never | tee out/safety-filter-limits-300.md
	$(PY) benchmarks/safety_filter.py --trials 1000 --previous --json docs/data/safety-filter-1k.json
	$(PY) benchmarks/safety_limits.py --trials 300 | tee out/safety-limits-300.md
	$(PY) benchmarks/safety_limits.py --trials 1000 --supervisors proposed+backup | tee out/safety-limits-1k.md
	$(PY) benchmarks/backup_escape.py --trials 1000 1500 --set escape_for=6 | tee out/backup-escape.md
	$(PY) benchmarks/comparators_tuning.py --trials 200 --check 500 --comparators cbf | tee out/comparators-tuning-cbf.md
	$(PY) benchmarks/comparators_tuning.py --trials 200 --check 500 --comparators orca | tee out/comparators-tuning-orca.md
	$(MAKE) docs-data

clean:
	rm -rf $(VENV) out build site *.egg-info src/*.egg-info
