# screwcell: a fresh machine needs `make demo` (set up + the main job) and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.bench-installed
OUT ?= out/demo
SCENARIO ?= default
export DRAKE_ALLOW_NETWORK ?= meshcat
# one BLAS thread per process: threaded BLAS on 2 shared cores made template fits 20-70x slower
export OPENBLAS_NUM_THREADS ?= 1
# test processes: the suite's simulations run two at a time on a 2-core machine
TEST_WORKERS ?= 2

.PHONY: demo test bench setup clean

$(STAMP): pyproject.toml
	@bash .ci/system-deps || echo "screwcell: continuing without the system packages above (rendering may fail)"
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	@touch $(BENCH_STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/screwcell simulate --scenario $(SCENARIO) --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

bench: $(BENCH_STAMP)
	$(PY) bench/run_all.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) out
