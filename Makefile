# auvctl: set-up, tests and benchmarks. `make test` builds its own environment from nothing.
PYTHON ?= python3
VENV ?= .venv
# torch comes first and pinned, from the CPU wheel on disk; override e.g. TORCH_SPEC="torch==2.13.0+cpu".
TORCH_SPEC ?= torch==2.13.0
PIP_FLAGS ?= --disable-pip-version-check
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test test-live test-cluster test-all test-fast lint bench policy clean

$(STAMP): pyproject.toml
	@test -f auvctl/conf/compare.yaml || { echo "auvctl/conf must be the link to conf/ that git checks out; in a checkout without symlinks (core.symlinks=false, a zip) run: git config core.symlinks true && git checkout -- auvctl/conf"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install $(PIP_FLAGS) -q --upgrade pip setuptools wheel
	$(BIN)/python -m pip install $(PIP_FLAGS) -q "$(TORCH_SPEC)"
	$(BIN)/python -m pip install $(PIP_FLAGS) -q -e ".[dev]"
	@echo "Compiling the simulation kernels (numba, once; later runs load them from cache)..."
	$(BIN)/python -c "import auvctl; auvctl.simulate('sim.duration=0.1'); auvctl.simulate('controller=diismc', 'sim.duration=0.1')"
	touch $(STAMP)

install: $(STAMP)

# The main job: SMC, IISMC and DIISMC on the paper's evaluation scenario, beside the paper's Table 4,
# tracked in the local MLflow store; then its reproduction report (HTML, also logged to the run).
demo: install
	$(BIN)/auvctl compare experiment=paper_table4
	$(BIN)/auvctl report
	@echo "Results: MLflow store runs/mlflow.db, artifacts in runs/artifacts, Hydra outputs in runs/outputs."
	@echo "Open the UI with: $(BIN)/auvctl ui   (it prints the URL of the runs page, results in view)"

# Everything but the live tier (11-12 min here, 2 cores): physics, configs, every command through the
# CLI in process, its runs in MLflow, figures, reports, bad input.
test: install
	$(BIN)/python -m pytest -q -m "not live and not cluster"

# The live tier (~18 min here): auvctl processes killed (-9), signalled and raced on a fresh store,
# a full and a read-only disk, parallel workers and executors (joblib's workers, submitit, a live Ray head),
# a live `mlflow server`, the MLflow UI in Chromium. Tests marked @pytest.mark.live (pyproject.toml).
test-live: install
	$(BIN)/python -m pytest -q -m "live and not cluster"

# The cluster tier (tests/test_cluster.py, ~5 min here): a PostgreSQL server of its own (initdb; as
# the postgres user when root), an mlflow server on it, a two-node Ray on loopback with a node killed
# mid-eval, and a single-node SLURM with accounting (munged, MariaDB, slurmdbd, slurmctld, slurmd);
# each torn down by its process group. A part this machine lacks is skipped with its reason.
test-cluster: install
	$(BIN)/python -m pytest -q -rs -m cluster

# The first two tiers in one session (.ci/run runs the three one after the other).
test-all: install
	$(BIN)/python -m pytest -q -m "not cluster"

# The inner loop: the model's physics, the integrator, scenarios, metrics, every config option
# and the import direction (~50 s here); `make test` runs more, `make test-all` everything.
FAST_TESTS := tests/test_vehicle.py tests/test_integrator.py tests/test_scenario.py tests/test_metrics.py \
	tests/test_config.py tests/test_architecture.py
test-fast: install
	$(BIN)/python -m pytest -q $(FAST_TESTS)

lint: install
	$(BIN)/ruff check auvctl tests benchmarks

bench: install
	$(BIN)/pip install -q -e ".[bench]"  # stable-baselines3, the baseline of bench_train.py
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_cli.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_front.py
	$(BIN)/python benchmarks/bench_train.py

# Train the DIISMC gain schedule with the defaults (env=schedule: 200 episodes of 10 s, DDPG) for
# training seeds 0, 1, 2 in parallel (~3-4 min on 2 cores), then install seed 0's policy (the
# default seed, never the best one), its config and every seed's summary as the shipped policy.
policy: install
	mkdir -p runs/policy
	cd runs/policy && ../../$(BIN)/auvctl train --seeds 3 --json > train.json
	$(BIN)/python -m auvctl.policies runs/policy/train.json

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
