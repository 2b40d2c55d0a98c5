# Two commands on a fresh machine: `make run` and `make test`. Both create .venv and
# install the locked dependencies on first use: requirements.lock pins every package
# (exact versions, made by uv's `uv pip compile` from pyproject.toml's ranges and the
# extras in LOCK_EXTRAS), then the project itself is installed with --no-deps.
# After a change of the dependencies in pyproject.toml, `make lock` rewrites the lock.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LOCK_EXTRAS := dev cluster docs
UV_VERSION := 0.13.15

.PHONY: run test test-wheel docs test-rl lint bench lock mutate clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml $(LOCK) | $(PY)
	$(PY) -m pip install --quiet -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/testbed check

# The suite on every core (pytest-xdist): each test is deterministic and writes only under
# its own tmp_path. Work-stealing: a worker that runs out of tests takes half of another's
# queue, so the files of long tests (grading, the report's) do not leave one core idle at
# the end.
test: $(STAMP)
	$(PY) -m pytest -n auto --dist worksteal

# The wheel as a user gets it: built, installed with its declared dependencies only into
# a fresh venv, and run from a folder outside the checkout (scripts/test-wheel).
test-wheel: $(STAMP)
	PYTHON=$(PY) bash scripts/test-wheel

# The documentation site (docs/, Sphinx + MyST): warnings are errors, so a broken link
# between pages, a page missing from the toctrees or a docstring that does not parse
# fails the build. Its pages' code blocks run in tests/test_docs.py (make test).
docs: $(STAMP)
	rm -rf docs/_build
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

# The optional RL extra: torch's CPU build first (a plain `torch` would pull a CUDA one),
# then stable-baselines3; runs the tests marked rl (deselected by `make test`).
test-rl: $(STAMP)
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[rl]"
	$(PY) -m pytest -m rl

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# Resolve pyproject.toml's ranges (and the extras LOCK_EXTRAS) to exact versions for
# every platform and Python the project supports (--universal).
lock: | $(PY)
	$(PY) -m pip install --quiet "uv==$(UV_VERSION)"
	$(VENV)/bin/uv pip compile pyproject.toml $(addprefix --extra ,$(LOCK_EXTRAS)) \
	  --universal --quiet --custom-compile-command "make lock" -o $(LOCK)

# Mutation testing (not part of `test`): mutmut over the checks, the closed forms and
# the laws ([tool.mutmut] in pyproject.toml), then the hand-written mutants of
# tests/named_mutants.py. Prints the survivors and the kill rate.
mutate: $(STAMP)
	$(PY) -m pip install --quiet "mutmut==3.10.0"
	$(VENV)/bin/mutmut run --max-children 2
	$(VENV)/bin/mutmut results
	$(PY) -m tests.mutation_report
	$(PY) -m tests.named_mutants

clean:
	rm -rf $(VENV) mutants docs/_build docs/_generated logs/*.rrd logs/*.png logs/*.md logs/*.html logs/*.json logs/*.npz logs/*.parquet logs/*.csv logs/figures
