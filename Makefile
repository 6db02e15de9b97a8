# Quick start: `make run` (the main job on defaults) and `make test`.
# Both create (or reuse) the virtual environment .venv and install what they need; both are safe to rerun.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out

.PHONY: run test test-slow bench venv clean

venv: $(STAMP)

# torch==2.13.0 first: on these machines it is a local CPU build; any other torch request pulls a CUDA build.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[train,datasets,ray,render,test,bench]"
	@touch $(STAMP)

## The main job on defaults: demo episodes of both environments, the paper's four problems solved by the expert,
## and the quick benchmark (datasets, BC, DAgger, PPO and baselines on the held-out suites; prints the table).
run: $(STAMP)
	$(PY) -m rr_env demo --out $(OUT)/demo
	$(PY) -m expert paper --out $(OUT)/paper
	$(PY) -m training.benchmark --config quick --out $(OUT)/benchmark --no-progress

## The default test suite (slow tests deselected; see test-slow).
test: $(STAMP)
	$(PY) -m pytest -q

## The slow tests only (long solver suites, convergence studies).
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

## Every benchmark of benchmarks/ (the README's figures): env speed, integrators, expert vs CasADi+IPOPT, datasets, issue-9 classes.
## The expert's run single-threaded BLAS (OMP_NUM_THREADS=1): on a shared machine threaded BLAS oversubscribes the cores.
bench: $(STAMP)
	$(PY) benchmarks/bench_env.py --markdown --compile-time
	$(PY) benchmarks/integrator_accuracy.py
	OMP_NUM_THREADS=1 $(PY) benchmarks/convergence_order.py --casadi
	OMP_NUM_THREADS=1 $(PY) benchmarks/expert_startup.py
	OMP_NUM_THREADS=1 $(PY) benchmarks/expert_profile.py
	OMP_NUM_THREADS=1 $(PY) benchmarks/bench_expert.py --n 200
	$(PY) benchmarks/bench_datasets.py --all
	OMP_NUM_THREADS=1 $(PY) benchmarks/physical_arms.py
	$(PY) benchmarks/replay_accuracy.py
	OMP_NUM_THREADS=1 $(PY) benchmarks/certificate_cost.py --N 32 64 128 --repeat 20
	OMP_NUM_THREADS=1 $(PY) benchmarks/certificate_survey.py --N 64 --starts 16 --tasks 20
	OMP_NUM_THREADS=1 $(PY) benchmarks/free_time_curve.py --N 64 --w 1e3 1e4 1e5 --out $(OUT)/free_time
	OMP_NUM_THREADS=1 $(PY) benchmarks/torque_limits.py --out $(OUT)/limits
	OMP_NUM_THREADS=1 $(PY) benchmarks/final_value_check.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
