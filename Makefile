# railrig: set-up, demo and tests.  `make demo` and `make test` are all a new user needs.
#
# Both install the exact versions of requirements/lock.txt (pip constraints: the set this test
# suite passed with, written by `make lock`); `make demo` only the runtime dependencies,
# `make test` adds the test extras.  `make test-latest` tries the newest versions that
# pyproject.toml allows, in a separate environment.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
LOCK   := requirements/lock.txt
RUNTIME_STAMP := $(VENV)/.installed-runtime
TEST_STAMP    := $(VENV)/.installed-test
STAMP  := $(TEST_STAMP)
LATEST := .venv-latest
LOCK_VENV := build/lock-venv
ONE_THREAD := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
# the BLAS kernel sets of other CPUs (OpenBLAS picks one at run time; the rounding differs)
CORETYPES ?= Prescott Sandybridge Haswell SkylakeX
# the numerics-heavy part of the suite, run once per kernel set by `make portability`
PORTABILITY_TESTS ?= tests/test_spectrum.py tests/test_modal.py tests/test_assembly.py \
	tests/test_constraints.py tests/test_rfe.py tests/test_frequency.py tests/test_timeresp.py \
	tests/test_structure.py tests/test_reduction.py tests/test_stochastic.py \
	tests/test_sensitivity.py tests/test_stability.py tests/test_wheelrail.py \
	tests/test_stands.py tests/test_hydraulics.py tests/test_blocks.py tests/test_modalid.py \
	tests/test_spectral.py tests/test_updating.py tests/test_signals.py tests/test_comfort.py \
	tests/test_track.py tests/test_steppedsine.py tests/test_randomtest.py tests/test_running.py \
	tests/test_largescale.py tests/test_oma.py tests/test_correlation.py tests/test_twist.py \
	tests/test_rotation.py tests/test_replication.py tests/test_companion.py \
	tests/test_frequency_scale.py tests/test_numerics.py tests/test_decoupling.py

.PHONY: demo test venv lint bench clean system-deps lock test-latest portability docs-check docs-check-fast

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# runtime dependencies only (what `make demo` needs), at the locked versions
$(RUNTIME_STAMP): pyproject.toml $(LOCK) $(VENV)/bin/python
	$(PY) -m pip install --quiet -c $(LOCK) -e .
	touch $(RUNTIME_STAMP)

# the test extras on top, same constraints; then the output-only identification oracle
# koma-python without its declared dependencies: koma.oma needs only numpy and scipy, while the
# dependencies it declares (pyvista, vtk, jupyter widgets) serve its plots, which no test uses
ORACLE := koma-python==1.3.6
$(TEST_STAMP): $(RUNTIME_STAMP)
	$(PY) -m pip install --quiet -c $(LOCK) -e '.[test]'
	$(PY) -m pip install --quiet --no-deps $(ORACLE)
	touch $(TEST_STAMP)

venv: $(TEST_STAMP)

# The showcase: report of the coach on the vertical stand (HTML + PDF), its path and mode table.
demo: $(RUNTIME_STAMP)
	mkdir -p out
	$(VENV)/bin/railrig report coach-on-stand -o out/coach-on-stand.html --pdf out/coach-on-stand.pdf

# ruff, then the tests and every docstring example of the package (--doctest-modules)
test: $(TEST_STAMP)
	$(VENV)/bin/ruff check src tests benchmarks tools
	$(ONE_THREAD) $(PY) -m pytest -q tests src/railrig --doctest-modules
	$(MAKE) docs-check-fast

# The shell examples of the pages, run and compared with the output they show
# (tools/run_docs.py; its docstring gives the block syntax).  Fast: README.md only.
docs-check-fast: $(TEST_STAMP)
	$(ONE_THREAD) $(PY) tools/run_docs.py --fast

docs-check: $(TEST_STAMP)
	$(ONE_THREAD) $(PY) tools/run_docs.py

# The numerics-heavy tests under each OpenBLAS kernel set this CPU can run, then once with two
# BLAS threads.  A kernel set needing an instruction set the CPU lacks is skipped (named).
portability: $(TEST_STAMP)
	@fail=0; flags=$$(grep -m1 '^flags' /proc/cpuinfo 2>/dev/null); \
	for ct in $(CORETYPES); do \
	  case $$ct in SkylakeX) need=avx512f;; Haswell) need=avx2;; Sandybridge) need=avx;; *) need=;; esac; \
	  if [ -n "$$need" ] && ! echo " $$flags " | grep -q " $$need "; then \
	    echo "== OPENBLAS_CORETYPE=$$ct: skipped, this CPU lacks $$need"; continue; fi; \
	  echo "== OPENBLAS_CORETYPE=$$ct"; \
	  OPENBLAS_CORETYPE=$$ct $(ONE_THREAD) $(PY) -m pytest -q -p no:cacheprovider $(PORTABILITY_TESTS) || fail=1; \
	done; \
	echo "== 2 BLAS threads"; \
	RAILRIG_TEST_BLAS_THREADS=2 OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 MKL_NUM_THREADS=2 \
	  $(PY) -m pytest -q -p no:cacheprovider $(PORTABILITY_TESTS) || fail=1; \
	exit $$fail

# Refresh the lock deliberately: a fresh environment from the ranges in pyproject.toml, the
# whole suite run in it, then its exact versions written to requirements/lock.txt.
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(LOCK_VENV)/bin/python -m pip install --quiet -e '.[test]'
	$(LOCK_VENV)/bin/python -m pip install --quiet --no-deps $(ORACLE)
	$(ONE_THREAD) $(LOCK_VENV)/bin/python -m pytest -q -p no:cacheprovider
	mkdir -p requirements
	{ echo "# Exact versions the railrig test suite passed with: pip constraints for make demo"; \
	  echo "# and make test. Written by 'make lock' on $$(date -u +%Y-%m-%d) with"; \
	  echo "# $$($(LOCK_VENV)/bin/python --version) from the ranges in pyproject.toml; do not edit."; \
	  $(LOCK_VENV)/bin/python -m pip freeze --exclude-editable | LC_ALL=C sort; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf $(LOCK_VENV)

# The newest versions pyproject.toml allows, in their own environment: drift shows here first.
test-latest:
	test -x $(LATEST)/bin/python || $(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[test]'
	$(LATEST)/bin/python -m pip install --quiet --upgrade --no-deps koma-python
	$(LATEST)/bin/python -m pip list --format=freeze | grep -iE '^(numpy|scipy|control|slycot)=='
	$(ONE_THREAD) $(LATEST)/bin/python -m pytest -q -p no:cacheprovider

lint: $(TEST_STAMP)
	$(VENV)/bin/ruff check src tests benchmarks tools

bench: $(TEST_STAMP)
	$(ONE_THREAD) $(PY) benchmarks/families.py

# System packages used by the browser and PDF tests (Debian): Chromium and pdftoppm.  Needs
# root (apt-get): `sudo make system-deps`.  Without them those tests are skipped, naming the
# command (under CI=true they fail instead).
system-deps:
	@if command -v chromium >/dev/null && command -v pdftoppm >/dev/null; then \
	  echo "system packages present"; \
	elif [ "$$(id -u)" != 0 ]; then \
	  echo "make system-deps installs chromium and poppler-utils with apt-get and needs root:" \
	       "run 'sudo make system-deps'" >&2; exit 1; \
	else \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	    chromium chromium-driver poppler-utils >/dev/null; \
	fi

clean:
	rm -rf $(VENV) $(LATEST) build *.egg-info src/*.egg-info
