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

## Benchmarks (environment speed, integrator accuracy, expert vs CasADi+IPOPT, convergence order).
bench: $(STAMP)
	$(PY) benchmarks/bench_env.py --markdown
	$(PY) benchmarks/integrator_accuracy.py
	$(PY) benchmarks/convergence_order.py --casadi
	$(PY) benchmarks/expert_profile.py
	$(PY) benchmarks/bench_expert.py --n 200
	$(PY) benchmarks/bench_datasets.py --all

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
