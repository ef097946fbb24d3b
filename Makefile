# screwcell: a fresh machine needs `make demo` (set up + the main job) and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.bench-installed
OUT ?= out/demo
SCENARIO ?= default
export DRAKE_ALLOW_NETWORK ?= meshcat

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
	$(PY) -m pytest -q

bench: $(BENCH_STAMP)
	$(PY) bench/run_all.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) out
