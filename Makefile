# dalog: `make demo` and `make test` work on a fresh machine with only Python.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
DALOG   = $(VENV)/bin/dalog
STAMP   = $(VENV)/.installed
DEMO    = demo-out


.PHONY: demo test test-latest lock lint mutate typecheck schemas recordings analysis assets bench soak clean venv view-png browser study-png fuzz

# Every Python dependency, of the package and of its dev extra, and the build backend,
# at an exact version with its hashes (docs/DEPENDENCIES.md). pip refuses a file whose hash
# is not in the lock, and a dependency that is not in it.
LOCK    = requirements.lock
LATEST  = .venv-latest

$(PY):
	$(PYTHON) -m venv $(VENV)

# The lock first (hashes required, nothing resolved), then dalog itself without
# dependencies and without a build environment of its own (its backend is in the lock),
# then the numba kernels compiled into their on-disk cache, so no first command waits.
$(STAMP): $(LOCK) pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --require-hashes -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	$(PY) -m dalog.learners.batch.warm
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(PY) -m dalog.demo $(DEMO)

lint: $(STAMP)
	$(VENV)/bin/ruff check dalog tests benchmarks analysis
	$(VENV)/bin/mypy dalog
	$(VENV)/bin/lint-imports --no-cache
	$(DALOG) schemas --check

# Two workers, a test file each at a time (module fixtures stay shared): 8.5 min instead
# of 13.5 on 2 cores; the fault tests' signal timing is tuned for a load of about 2-3.
# --no-skips: a test that skips fails (a fresh clone has all it needs; tests/conftest.py).
test: lint
	$(VENV)/bin/pytest -q -n 2 --dist loadfile --no-skips

# The lock again from pyproject's ranges, keeping every pin that still satisfies them
# (UPGRADE=1: the newest of everything); the Node tests' lock is refreshed by npm.
lock: $(STAMP)
	$(PY) -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['build-system']['requires'], sep='\n')" \
		| $(VENV)/bin/uv pip compile pyproject.toml - --all-extras --universal \
			--python-version 3.11 --generate-hashes --quiet $(if $(UPGRADE),--upgrade) \
			--custom-compile-command 'make lock' -o $(LOCK)
	cd tests/node && npm install --package-lock-only --no-audit --no-fund --silent

# Not in CI: a second virtual environment resolved from pyproject's ranges alone (the
# newest releases today, as `pip install dalog[dev]` would get), then lint and the suite.
# What it resolved: $(LATEST)/resolved.txt.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet -e '.[dev]'
	$(LATEST)/bin/python -m pip freeze --exclude-editable > $(LATEST)/resolved.txt
	$(LATEST)/bin/python -m dalog.learners.batch.warm
	touch $(LATEST)/.installed
	$(MAKE) test VENV=$(LATEST)

schemas: $(STAMP)
	$(DALOG) schemas --write

recordings: $(STAMP)
	$(PY) recordings/make_recordings.py

analysis: $(STAMP)
	$(PY) analysis/run_all.py

# dalog/data/nee.wav: the study station robot's nee, synthesised (dalog.record.drivers._behaviours).
assets: $(STAMP)
	$(PY) -m dalog.record.drivers._behaviours

# docs/view.png: the dashboard of a recording by the headless viewer, after the data has
# loaded (needs Debian's mesa-vulkan-drivers: apt-get install -y mesa-vulkan-drivers).
view-png: $(STAMP)
	CI=1 WGPU_BACKEND=vulkan $(DALOG) view recordings/tightening-stepwise.mcap \
		--screenshot docs/view.png --window-size 1600x1000 --force

# Debian's Chromium and ChromeDriver, for the study station's browser tests, and the
# Japanese font of its participant page (apt-get: needs root; .ci/run calls this).
browser:
	@if command -v chromium >/dev/null && command -v chromedriver >/dev/null \
		&& fc-list 2>/dev/null | grep -q "Noto Sans CJK"; then :; else \
		apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q \
			chromium chromium-driver fonts-noto-cjk; fi

# docs/study-participant.png and docs/study-console.png: both pages of a scripted session
# in headless Chromium, as the participant and the experimenter see them.
study-png: $(STAMP) browser
	$(PY) tests/study/screenshots.py docs

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

# 1,002 live sessions killed at seeded random points (not in CI): trials per fault, turns
# lost, finished files failing verify, tracebacks, hangs; then 60 hostile files x every
# read command: tracebacks, hangs, disagreements between commands, peak RSS
soak: $(STAMP)
	$(PY) tests/faults.py --trials $${TRIALS:-1002}
	$(PY) tests/soak_reads.py --files $${FILES:-60}

# Coverage-guided fuzzing (atheris) of the MCAP reader and of the protocol line parser,
# FUZZ_SECONDS each (.ci/run: 45); a crash stops it, written to tests/fuzz/crashes/
# (tests/fuzz/run.py says what to do with it).
FUZZ_SECONDS ?= 900
fuzz: $(STAMP)
	$(PY) tests/fuzz/run.py mcap $(FUZZ_SECONDS)
	$(PY) tests/fuzz/run.py lines $(FUZZ_SECONDS)

# Mutation testing of the pure core (not in CI; docs/TESTING.md): mutmut mutates the learners,
# the session core, the lexicon and the turn protocol ([tool.mutmut] in pyproject) and runs
# the tests that reach each mutant, in mutants/; then the score of each module. A second run
# re-tests only what changed. MUTATE_JOBS=1 on a busy machine.
mutate: $(STAMP)
	$(VENV)/bin/mutmut run --max-children $${MUTATE_JOBS:-2}
	$(PY) tests/mutation_scores.py mutants

clean:
	rm -rf $(DEMO) $(LATEST) mutants .pytest_cache .mypy_cache .ruff_cache
