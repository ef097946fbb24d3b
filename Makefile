# screwcell: the two commands a fresh machine needs are `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out/demo
SCENARIO ?= default

.PHONY: demo test bench setup clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,bench]'
	@touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/screwcell simulate --scenario $(SCENARIO) --out $(OUT)

test: $(STAMP)
	DRAKE_ALLOW_NETWORK=meshcat $(PY) -m pytest -q

bench: $(STAMP)
	DRAKE_ALLOW_NETWORK=meshcat $(PY) bench/run_all.py

clean:
	rm -rf $(VENV) out
