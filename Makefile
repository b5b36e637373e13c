# dalog: `make demo` and `make test` work on a fresh machine with only Python.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
DALOG   = $(VENV)/bin/dalog
STAMP   = $(VENV)/.installed
DEMO    = demo-out


.PHONY: demo test lint typecheck schemas recordings analysis bench soak clean venv view-png

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(PY) -m dalog.demo $(DEMO)

lint: $(STAMP)
	$(VENV)/bin/ruff check dalog tests benchmarks analysis
	$(VENV)/bin/mypy dalog
	$(DALOG) schemas --check

# Two workers, a test file each at a time (module fixtures stay shared): 8.5 min instead
# of 13.5 on 2 cores; the fault tests' signal timing is tuned for a load of about 2-3.
test: lint
	$(VENV)/bin/pytest -q -n 2 --dist loadfile

schemas: $(STAMP)
	$(DALOG) schemas --write

recordings: $(STAMP)
	$(PY) recordings/make_recordings.py

analysis: $(STAMP)
	$(PY) analysis/run_all.py

# docs/view.png: the dashboard of a recording by the headless viewer, after the data has
# loaded (needs Debian's mesa-vulkan-drivers: apt-get install -y mesa-vulkan-drivers).
view-png: $(STAMP)
	CI=1 WGPU_BACKEND=vulkan $(DALOG) view recordings/tightening-stepwise.mcap \
		--screenshot docs/view.png --window-size 1600x1000 --force

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

# 1,002 live sessions killed at seeded random points (not in CI): trials per fault, turns
# lost, finished files failing verify, tracebacks, hangs
soak: $(STAMP)
	$(PY) tests/faults.py --trials $${TRIALS:-1002}

clean:
	rm -rf $(DEMO) .pytest_cache .mypy_cache .ruff_cache
