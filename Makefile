# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# make test runs on TEST_WORKERS pytest-xdist workers (tests/conftest.py: longest first, shared
# fixtures grouped, exclusive tests alone); TEST_WORKERS=0 runs in one process.
TEST_WORKERS ?= 2

.PHONY: demo test check lint format bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m simhost.demo

test: $(STAMP)
	$(PY) -m pytest -q --durations=25 -n $(TEST_WORKERS) --dist loadgroup

# the inner loop: unit and contract tests (no sockets, no processes)
check: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) tests/unit tests/contract

lint: $(STAMP)
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/ruff check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) benchmarks/plan.py
	$(PY) benchmarks/companion_latency.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache out
