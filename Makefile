# Set-up and the two README commands. `make run` and `make test` build .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv run baselines figures tables test test-fast gpu-check gpu-wheels clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[dev]'
	# the fused CPU kernels compile once here (~50 s of CPU), not in the first run or test that needs them
	$(PY) -c "from minklocpp.sparse.fused_backend import prebuild; prebuild()"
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

# The README's ablation tables and the claims table, regenerated from the run summaries committed under
# docs/results/ (docs/results/README.md says which sweep made each and how to add runs).
RESULTS ?= docs/results/modality docs/results/loss_weights docs/results/shortcut docs/results/optuna docs/results/pooling docs/results/aggregation docs/results/recipes docs/results/recipes_converged docs/results/modality_converged docs/results/loss_weights_converged docs/results/dropout_converged docs/results/recipes_v2_converged docs/results/procedure_sweep docs/results/procedure_converged docs/results/conditions
# The generalisation protocols (docs/generalisation.md): unseen towns, reverse revisits, rotated queries
TOWNS ?= docs/results/towns docs/results/towns_reverse docs/results/towns_rotation
tables: $(STAMP)
	$(PY) src/report.py $(RESULTS) --baselines docs/results/baselines --out docs/results/tables.md
	$(PY) src/report.py $(RESULTS) --baselines docs/results/baselines --claims --out docs/results/claims.md
	$(PY) -m minklocpp.reporting.sync_page docs/results.md docs/results/tables.md docs/results/claims.md
	$(PY) src/report.py $(TOWNS) --baselines $(TOWNS) --out docs/results/towns.md

# The test suite CI runs: everything except GPU-only tests, one pytest-xdist worker per logical CPU, each file
# on one worker so that its fixtures are made once (TEST_JOBS=0: one process); the 25 slowest are listed. One
# thread per worker unless OMP_NUM_THREADS says otherwise: on 2 idle cores the suite took 15:21 this way, 18:07
# with torch's 2 threads per worker (commit 366ddb9); the tests that depend on the thread count set their own.
TEST_JOBS ?= logical
test: $(STAMP)
	OMP_NUM_THREADS=$${OMP_NUM_THREADS:-1} $(PY) -m pytest -m "not gpu" -q -n $(TEST_JOBS) --dist loadfile --durations=25

# The prepared GPU check (benchmarks/gpu.py): gpu-marked tests, paper-scale timings, one JSON with peak GPU
# memory; <= 8 minutes; prints "skipped: no CUDA" and exits 0 without CUDA. Runs with the machine's own
# Python (no virtualenv); missing packages come offline from wheels/ (make gpu-wheels, here, beforehand).
GPU_PYTHON ?= python3
gpu-check:
	$(GPU_PYTHON) benchmarks/gpu.py

# Wheels for a CUDA machine with PyTorch 2.11 / Python 3.12 but not this suite's environment (about 40 MB;
# add GPU_WHEELS_EXTRA=scipy if that machine lacks scipy: +35 MB).
GPU_WHEELS_EXTRA ?=
gpu-wheels: $(STAMP)
	$(PY) -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --platform manylinux2014_x86_64 \
		--platform manylinux_2_28_x86_64 --implementation cp -d wheels hydra-core==1.3.8 omegaconf==2.3.1 \
		pytorch-metric-learning==2.9.0 faiss-cpu==1.16.1 pytest iniconfig pluggy pygments packaging $(GPU_WHEELS_EXTRA)
	$(PY) -m pip wheel -q --no-deps -w wheels antlr4-python3-runtime==4.9.3

clean:
	rm -rf $(VENV) outputs logs data/synthetic
