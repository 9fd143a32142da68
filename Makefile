# Set-up and entry points. `make release` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
CORES  ?= 2
TEST_WORKERS ?= 2

.PHONY: release release-slurm data test test-slurm lint bench report clean

$(VENV)/.installed: pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $@

## release: build the whole release (synthetic demo recordings by default), baseline included
release: $(VENV)/.installed
	$(BIN)/snakemake --cores $(CORES) release

## release-slurm: the release built locally and by a single-node SLURM cluster (root; Debian's
## packages installed when missing), the two SHA256SUMS compared; FAULTS=--faults adds a
## scancel and a node set DOWN mid-build, and a rerun. Exits non-zero on any difference.
release-slurm: $(VENV)/.installed
	$(BIN)/python tools/slurm_release.py $(FAULTS)

## data: the release without the baseline
data: $(VENV)/.installed
	$(BIN)/snakemake --cores $(CORES) data

## test: the test suite (ruff and snakemake --lint run inside it; a short build through a
## single-node SLURM cluster where root can start one), the cluster's fault test aside; in
## TEST_WORKERS processes, a test file to one process (its module fixtures are built once)
test: $(VENV)/.installed
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not cluster"

## test-slurm: the reduced release-slurm with faults (two short recordings, a job cancelled,
## the node set DOWN, a job killed for memory) on a single-node SLURM cluster made here (root)
test-slurm: $(VENV)/.installed
	$(BIN)/python -m pytest -q -m cluster tests/cluster

## lint: ruff and snakemake --lint alone
lint: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/snakemake --lint

## report: the QA report of the last build
report: $(VENV)/.installed
	$(BIN)/snakemake --report release/report.html release

## bench: the benchmarks (installs the benchmark-only references, e.g. tonic)
bench: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -r requirements-bench.lock
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf work release data/synthetic .snakemake logs benchmarks/out
