# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# The venv is installed from requirements.lock (exact versions with hashes, Python 3.11), then
# this tree without its dependencies; `make lock` refreshes the lock on purpose (pip-tools, in a
# tool venv of its own: installing never needs it).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LOCK_VENV := .venv-lock

# make test runs on TEST_WORKERS pytest-xdist workers (tests/conftest.py: longest first, shared
# fixtures grouped, exclusive tests alone); TEST_WORKERS=0 runs in one process. 4 on 2 cores:
# the missions wait on simulated time and sockets as much as they compute (measured from a
# fresh clone: 2 workers 16 min 24 s at load 6-13, 3 workers 11 min 45 s, 4 workers 10 min 12 s,
# 1.8 cores busy on average). make check (unit + contract: pure computation) uses CHECK_WORKERS.
TEST_WORKERS ?= 4
CHECK_WORKERS ?= 2

.PHONY: demo test check lint format bench clean venv lock

venv: $(STAMP)

$(STAMP): $(LOCK) pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

lock:
	test -x $(LOCK_VENV)/bin/pip-compile || \
		{ $(PYTHON) -m venv $(LOCK_VENV) && $(LOCK_VENV)/bin/pip install --quiet pip-tools; }
	$(LOCK_VENV)/bin/pip-compile --quiet --upgrade --extra test --generate-hashes \
		--no-emit-index-url --no-emit-find-links --strip-extras -o $(LOCK) pyproject.toml

demo: $(STAMP)
	$(BYTECODE)
	$(PY) -m simhost.demo

# Byte-compile the tree first: with PYTHONDONTWRITEBYTECODE set (as on this machine), a fresh
# clone's companion, mission and worker processes would each compile the project again (ten
# companions or more a mission; importing the companion: 0.42 s of CPU uncompiled, 0.35 s compiled).
BYTECODE := $(PY) -m compileall -q -j 0 companion simhost protocol tests

test: $(STAMP)
	$(BYTECODE)
	$(PY) -m pytest -q --durations=25 -n $(TEST_WORKERS) --dist loadgroup

# the inner loop: unit and contract tests (no sockets, no processes)
check: $(STAMP)
	$(BYTECODE)
	$(PY) -m pytest -q -n $(CHECK_WORKERS) tests/unit tests/contract

lint: $(STAMP)
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) benchmarks/plan.py
	$(PY) benchmarks/companion_latency.py

clean:
	rm -rf $(VENV) $(LOCK_VENV) build *.egg-info .pytest_cache out
