# Set-up and the two README commands. `make run` and `make test` build .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv run baselines figures test test-fast clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

# The main job on the embedded default (synthetic benchmark): the training-free baselines (the floor,
# ~1 min), then training, which prints its test results beside that floor.
run: $(STAMP) baselines
	$(PY) src/train.py

# Training-free baselines on the synthetic test set, each tuned on the validation set (logs/baseline/).
BASELINES ?= bev_grid,scan_context,tiny_image,hog,fused
baselines: $(STAMP)
	OMP_NUM_THREADS=1 $(PY) src/baseline.py -m baseline=$(BASELINES)

# The README's figures from the run directories that measured them (docs/learning.md, README: the commands).
#   make figures RUNS="logs/train/multiruns/<date> logs/train/runs/<date> ..."
figures: $(STAMP)
	test -n "$(RUNS)" || { echo "make figures RUNS='<run or multirun dirs>' (see docs/learning.md)"; exit 2; }
	$(PY) src/report.py $(RUNS) --plots docs/figures --out docs/figures/report.md

# The test suite CI runs: everything except GPU-only tests.
test: $(STAMP)
	$(PY) -m pytest -m "not gpu" -q

clean:
	rm -rf $(VENV) outputs logs data/synthetic
