# Everything a fresh machine needs: `make demo` runs the main job, `make test` runs the tests.
# Both create .venv and install the tested set from constraints.txt first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
EXTRAS ?= test,zoo,progress,ray

.PHONY: install test lint demo clean

$(STAMP): setup.cfg pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip setuptools wheel
	# torch first and exact: anything looser pulls a CUDA build.
	$(PIP) install -q -c constraints.txt torch==2.13.0
	$(PIP) install -q -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

install: $(STAMP)

lint: install
	$(PY) -m ruff check sb3_goalgan tests benchmarks

test: install
	$(PY) -m ruff check sb3_goalgan tests benchmarks
	OMP_NUM_THREADS=1 $(PY) -m pytest -n 2 -q --durations=15 tests

demo: install
	OMP_NUM_THREADS=1 $(PY) -m sb3_goalgan.demo --out demo_output

clean:
	rm -rf $(VENV) demo_output .pytest_cache
