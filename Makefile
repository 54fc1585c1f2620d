# Set-up and the two README commands. `make run` and `make test` build .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv run test test-fast clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

# The main job on the embedded default (synthetic benchmark).
run: $(STAMP)
	$(PY) src/train.py

# The test suite CI runs: everything except GPU-only tests.
test: $(STAMP)
	$(PY) -m pytest -m "not gpu" -q

clean:
	rm -rf $(VENV) outputs logs data/synthetic
