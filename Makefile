# Each target installs what it needs into .venv first (torch's CPU build before the package,
# so pip never pulls a multi-GB CUDA build).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# The core (env, vector, client) tests also run against gymnasium 1.2.2, the version RLlib pins: gymnasium 1.2.2
# alone is installed into .gym122 and put ahead of the venv's 1.4 on PYTHONPATH (every other package of a venv
# resolved for 1.2.2 is the same version as this one's: measured with pip freeze), so the project supports
# gymnasium 1.2.2 and 1.4 without a second venv to install.
GYM122 := .gym122
STAMP_GYM122 := $(GYM122)/.installed
CORE_TESTS := tests/test_env_api.py tests/test_env_behaviour.py tests/test_vector.py tests/test_autoreset_modes.py \
	tests/test_core_views.py tests/test_torchrl.py tests/test_sb3.py tests/test_config.py tests/test_realism.py

.PHONY: run test lint docs core-tests mutation clean

# pip installs torch (pip's configuration may point at a local CPU build) and uv; uv installs the rest, which it
# resolves to the same versions as pip (compared with pip freeze) in a fraction of the time
# (docs/getting-started.md).  The bytecode is compiled at install, on every core: without it each of the
# suite's processes compiles what it imports (a fresh clone's suite: 238 s, against 201-213 s with it).
# compileall skips, quietly, torch's few files written for newer Pythons (they are never imported here).
# The stamp depends on this Makefile too: a venv made by an older install recipe is brought up to this one.
$(STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --no-compile torch==2.13.0 uv
	$(VENV)/bin/uv pip install --quiet --compile-bytecode --python $(PY) -e '.[dev,ray,docs,mo,fast]'
	$(PY) -c "import compileall, importlib.util, os; compileall.compile_dir(os.path.dirname(importlib.util.find_spec('torch').origin), quiet=2, workers=0)"
	touch $(STAMP)

$(STAMP_GYM122): $(STAMP)
	rm -rf $(GYM122)
	$(VENV)/bin/uv pip install --quiet --no-deps --target $(GYM122) 'gymnasium==1.2.2'
	touch $(STAMP_GYM122)

run: $(STAMP)
	MPLBACKEND=Agg $(VENV)/bin/swarmcb run --out results/main

# Lint (ruff check and format --check, configured in pyproject.toml); the docs build and the core tests on
# gymnasium 1.2.2 side by side (each is one process: together they keep both cores busy); then the suite in two
# worker processes (pytest-xdist; an idle worker takes tests from the busy one).
test: lint $(STAMP_GYM122)
	$(MAKE) --no-print-directory -j 2 docs core-tests
	MPLBACKEND=Agg $(PY) -m pytest -q -n 2 --dist worksteal

core-tests: $(STAMP_GYM122)
	PYTHONPATH=$(GYM122) $(PY) -c "import gymnasium; assert gymnasium.__version__ == '1.2.2', gymnasium.__version__"
	PYTHONPATH=$(GYM122) MPLBACKEND=Agg $(PY) -m pytest -q -p no:cacheprovider $(CORE_TESTS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The documentation site into site/; -W -n: a warning (a broken reference, a page outside the toctree) fails it.
docs: $(STAMP)
	rm -rf site
	MPLBACKEND=Agg $(VENV)/bin/sphinx-build -q -W -n --keep-going -b html docs site

# Mutation testing of the cores ([tool.mutmut] in pyproject.toml lists the modules and the fast tests; not part of
# make test, which it would outgrow on 2 cores): one mutant at a time, niced, then the score (docs/development.md).
# mutmut keeps its results in mutants/ and runs again only the mutants whose code or tests changed.
# MUTANTS='swarm_env.physics*' (fnmatch patterns of mutant names) runs part of them; MUTATION_JOBS=2 runs two at a
# time (nothing else heavy beside it). Then benchmarks/mutation_report.py writes the score and every survivor, each
# classed equivalent or killable, to docs/results/mutation/.
MUTANTS ?=
MUTATION_JOBS ?= 1
mutation: $(STAMP)
	MPLBACKEND=Agg nice -n 19 $(VENV)/bin/mutmut run --max-children $(MUTATION_JOBS) $(MUTANTS)
	$(VENV)/bin/python -m benchmarks.mutation_report --equivalent docs/results/mutation/equivalent.csv

clean:
	rm -rf $(VENV) $(GYM122) results .pytest_cache .hypothesis site mutants
