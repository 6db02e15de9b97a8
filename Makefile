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
## the quick benchmark (datasets, BC, DAgger, PPO and baselines on the held-out suites; prints the table) and the
## quick robustness sweep of its agents (model error, noise, delay, lag, pushes, off starts; prints the tables).
run: $(STAMP)
	$(PY) -m rr_env demo --out $(OUT)/demo
	$(PY) -m expert paper --out $(OUT)/paper
	$(PY) -m training.benchmark --config quick --out $(OUT)/benchmark --no-progress
	$(PY) -m training.robustness --config quick --benchmark $(OUT)/benchmark --out $(OUT)/robustness --no-progress

## The default test suite (slow tests deselected; see test-slow) on every core, then the linter, the formatter's
## check and the layers (the import-linter contracts of pyproject.toml).
test: $(STAMP)
	$(PY) -m pytest -q -n auto
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/lint-imports

## The slow tests only (long solver suites, convergence studies).
test-slow: $(STAMP)
	$(PY) -m pytest -q -n auto -m slow

## Every benchmark of benchmarks/, one after the other, each rewriting its file of results/ (--markdown results/<name>.md,
## a provenance header with command, date, commit, machine and versions); tables printed by the packages' own command
## lines go through python -m benchmarks.report.  The cheap ones first, then the expensive ones, then the learning
## benchmarks (hours on 2 cores; they reuse what make run left in $(OUT)/benchmark) and what needs their agents.
## The expert's benchmarks run single-threaded BLAS (OMP_NUM_THREADS=1): on a shared machine threaded BLAS
## oversubscribes the cores.
EXPERT := OMP_NUM_THREADS=1 $(PY)
REPORT := $(PY) -m benchmarks.report
bench: $(STAMP)
	$(PY) -m benchmarks.integrator_accuracy --markdown results/integrator_accuracy.md
	$(EXPERT) -m benchmarks.report --markdown results/paper_problems.md -- python -m expert table
	$(EXPERT) -m benchmarks.convergence_order --problems 1 2 4 --casadi --markdown results/convergence_order.md
	$(EXPERT) -m benchmarks.casadi_midpoint --N 64 --random 40 --seed 0 --markdown results/casadi_midpoint.md
	$(EXPERT) -m benchmarks.expert_startup --markdown results/expert_startup.md
	$(EXPERT) -m benchmarks.expert_profile --markdown results/expert_profile.md
	$(EXPERT) -m benchmarks.replay_accuracy --n 20 --seed 0 --markdown results/replay_accuracy.md
	$(EXPERT) -m benchmarks.final_value_check --markdown results/final_value_check.md
	$(EXPERT) -m benchmarks.certificate_cost --N 32 64 128 --repeat 20 --markdown results/certificate_cost.md
	$(EXPERT) -m benchmarks.expert_large_n --N 256 512 1024 2048 4096 --extra-tol 1e-9 --reference 2048 --markdown results/expert_large_n.md
	$(EXPERT) -m benchmarks.expert_suite --passive shoulder --n 200 --seed 0 --no-progress --markdown results/expert_suite_shoulder.md
	$(PY) -m benchmarks.bench_env --markdown results/bench_env.md --compile-time
	$(EXPERT) -m benchmarks.bench_overheads --markdown results/bench_overheads.md
	$(EXPERT) -m benchmarks.expert_suite --passive elbow --n 200 --seed 0 --no-progress --markdown results/expert_suite_elbow.md
	$(EXPERT) -m benchmarks.expert_suite --passive elbow --n 200 --seed 0 --max-torque 400 --no-progress --markdown results/expert_suite_elbow_400.md
	$(EXPERT) -m benchmarks.bench_expert --n 200 --no-chain --markdown results/bench_expert.md
	$(EXPERT) -m benchmarks.cold_classes --markdown results/cold_classes.md
	$(EXPERT) -m benchmarks.multistart_stop --n 50 --seeds 7 11 --markdown results/multistart_stop.md
	$(EXPERT) -m benchmarks.physical_arms --n 40 --seed 0 --markdown results/physical_arms.md
	$(EXPERT) -m benchmarks.certificate_survey --N 64 --starts 16 --tasks 100 --markdown results/certificate_survey.md
	$(EXPERT) -m benchmarks.free_time_curve --N 64 --w 1e3 1e4 1e5 --out $(OUT)/free_time --markdown results/free_time_curve.md
	$(EXPERT) -m benchmarks.free_time_scan --markdown results/free_time_scan.md
	$(EXPERT) -m benchmarks.torque_limits --elbow-tasks 53 112 152 155 166 --out $(OUT)/limits --markdown results/torque_limits.md
	$(EXPERT) -m benchmarks.windings_check --workers 2 --markdown results/windings_check.md
	$(EXPERT) -m benchmarks.tolerance_optimum --n 30 --ipopt --workers 2 --markdown results/tolerance_optimum.md
	$(EXPERT) -m benchmarks.suite_optimality --workers 2 --markdown results/suite_optimality.md
	$(EXPERT) -m benchmarks.library_duplicates --workers 2 --markdown results/library_duplicates.md
	$(EXPERT) -m benchmarks.elbow_cold_trace --workers 2 --markdown results/elbow_cold_trace.md
	$(EXPERT) -m benchmarks.control_precision --n 30 --workers 2 --markdown results/control_precision.md
	$(PY) -m benchmarks.bench_datasets --all --episodes-elbow 64 --episodes-shoulder 256 --repeats 5 --markdown results/bench_datasets.md
	$(PY) -m benchmarks.dataset_command --markdown results/dataset_command.md
	$(REPORT) --markdown results/benchmark_quick.md -- python -m training.benchmark --config quick --out $(OUT)/benchmark --no-progress
	$(REPORT) --markdown results/robustness_quick.md -- python -m training.robustness --config quick --benchmark $(OUT)/benchmark --out $(OUT)/robustness --no-progress
	$(REPORT) --markdown results/robustness_medium.md -- python -m training.robustness --config medium --benchmark $(OUT)/benchmark --out $(OUT)/robustness-medium --no-progress
	$(REPORT) --markdown results/benchmark_full.md -- python -m training.benchmark --config full --out $(OUT)/benchmark-full --no-progress
	$(REPORT) --markdown results/robustness_full.md -- python -m training.robustness --config full --benchmark $(OUT)/benchmark-full --out $(OUT)/robustness-full --no-progress
	$(EXPERT) -m benchmarks.windings_check --evals $(OUT)/benchmark-full/eval/*/*.json --markdown results/windings_check_evals.md
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveElbow-v0.npz --agent $(OUT)/benchmark-full/agents/RRPassiveElbow-v0/neural-plan --compare plan-library=$(OUT)/benchmark-full/agents/RRPassiveElbow-v0/plan-library bc=$(OUT)/benchmark-full/agents/RRPassiveElbow-v0/bc --workers 1 --markdown results/neural_plan_elbow.md
	$(PY) -m benchmarks.neural_plan_fit --atlas $(OUT)/benchmark-full/atlas/RRPassiveElbow-v0.npz --markdown results/neural_plan_fit_elbow.md
	$(PY) -m benchmarks.neural_plan_fit --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --piece-volume 120 --pieces 3 --lbfgs-steps 500 1500 --markdown results/neural_plan_fit_shoulder.md
	$(PY) -m benchmarks.neural_plan_gate --atlas $(OUT)/benchmark-full/atlas/RRPassiveElbow-v0.npz --markdown results/neural_plan_gate_elbow.md
	$(PY) -m benchmarks.neural_plan_gate --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --variants float32:4096:3000 float32:4096:10000 --markdown results/neural_plan_gate_shoulder.md
	$(PY) -m training.atlas build --passive elbow --out $(OUT)/atlas-4x8/elbow.npz --rounds 4 --seeds-per-round 8 --workers 2
	$(PY) -m training.learners.neural_plan --atlas $(OUT)/atlas-4x8/elbow.npz --out $(OUT)/atlas-4x8/neural-plan --min-rows 2 --workers 2
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/atlas-4x8/elbow.npz --agent $(OUT)/atlas-4x8/neural-plan --compare plan-library=$(OUT)/benchmark-full/agents/RRPassiveElbow-v0/plan-library bc=$(OUT)/benchmark-full/agents/RRPassiveElbow-v0/bc --workers 1 --markdown results/neural_plan_elbow_4x8.md
	$(PY) -m training.learners.neural_plan --atlas $(OUT)/atlas-4x8/elbow.npz --out $(OUT)/atlas-4x8/neural-plan-l500 --min-rows 2 --lbfgs-steps 500 --workers 1
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/atlas-4x8/elbow.npz --agent $(OUT)/atlas-4x8/neural-plan-l500 --workers 1 --markdown results/neural_plan_elbow_4x8_l500.md
	$(PY) -m training.learners.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --env RRPassiveShoulder-v0 --out $(OUT)/neural-plan/shoulder-pv120-l500 --piece-volume 120 --lbfgs-steps 500 --workers 1
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --agent $(OUT)/neural-plan/shoulder-pv120-l500 --compare plan-library=$(OUT)/benchmark-full/agents/RRPassiveShoulder-v0/plan-library bc=$(OUT)/benchmark-full/agents/RRPassiveShoulder-v0/bc --workers 1 --markdown results/neural_plan_shoulder.md
	$(PY) -m training.learners.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --env RRPassiveShoulder-v0 --out $(OUT)/neural-plan/shoulder-pv120-l500-g32-s0 --seed 0 --piece-volume 120 --lbfgs-steps 500 --gate-dtype float32 --gate-batch 4096 --workers 2
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --agent $(OUT)/neural-plan/shoulder-pv120-l500-g32-s0 --compare plan-library=$(OUT)/benchmark-full/agents/RRPassiveShoulder-v0/plan-library bc=$(OUT)/benchmark-full/agents/RRPassiveShoulder-v0/bc --workers 2 --markdown results/neural_plan_shoulder_seed0.md
	$(PY) -m training.learners.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --env RRPassiveShoulder-v0 --out $(OUT)/neural-plan/shoulder-pv120-l500-g32-s1 --seed 1 --piece-volume 120 --lbfgs-steps 500 --gate-dtype float32 --gate-batch 4096 --workers 2
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --agent $(OUT)/neural-plan/shoulder-pv120-l500-g32-s1 --workers 2 --markdown results/neural_plan_shoulder_seed1.md
	$(PY) -m training.learners.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --env RRPassiveShoulder-v0 --out $(OUT)/neural-plan/shoulder-pv120-l500-g32-s2 --seed 2 --piece-volume 120 --lbfgs-steps 500 --gate-dtype float32 --gate-batch 4096 --workers 2
	$(PY) -m benchmarks.neural_plan --atlas $(OUT)/benchmark-full/atlas/RRPassiveShoulder-v0.npz --agent $(OUT)/neural-plan/shoulder-pv120-l500-g32-s2 --workers 2 --markdown results/neural_plan_shoulder_seed2.md
	$(PY) -m benchmarks.elbow_modes --dataset $(OUT)/benchmark/datasets/rr-passive-elbow-expert-v1.npz --markdown results/elbow_modes.md
	$(PY) -m training.datasets generate --env RRPassiveElbow-v0 --episodes 1000 --seed 0 --out $(OUT)/elbow-1000 --workers 2 --no-progress
	$(PY) -m benchmarks.bc_data_scale --npz $(OUT)/elbow-1000/rr-passive-elbow-expert-v1.npz --sizes 125 250 500 1000 --markdown results/bc_data_scale_elbow.md
	$(PY) -m training.datasets generate --env RRPassiveElbow-v0 --episodes 4000 --seed 0 --out $(OUT)/elbow-4000 --workers 2 --no-progress
	$(PY) -m benchmarks.bc_data_scale --npz $(OUT)/elbow-4000/rr-passive-elbow-expert-v1.npz --sizes 1000 2000 4000 --markdown results/bc_data_scale_elbow_large.md
	$(PY) -m benchmarks.bc_data_scale --npz $(OUT)/elbow-1000/rr-passive-elbow-expert-v1.npz --winding 0 0 --sizes 100 200 --markdown results/bc_one_class_elbow.md
	$(PY) -m benchmarks.dagger_label_classes --datasets-path $(OUT)/benchmark/datasets --agent $(OUT)/benchmark/agents/RRPassiveElbow-v0/bc --episodes 100 --beta 0.3 --cold-episodes 20 --cold-every 8 --markdown results/dagger_label_classes.md
	$(PY) -m benchmarks.bc_data_scale --npz $(OUT)/elbow-1000/rr-passive-elbow-expert-v1.npz --winding-all 0 0 --sizes 100 200 1000 --markdown results/bc_all_classes_elbow.md
	$(PY) -m benchmarks.plan_library_scale --npz $(OUT)/elbow-1000/rr-passive-elbow-expert-v1.npz --demos 1000 --extra 0 2000 6000 --markdown results/plan_library_elbow.md
	$(PY) -m benchmarks.plan_network_scale --library $(OUT)/benchmark/agents/RRPassiveElbow-v0/plan-library --env RRPassiveElbow-v0 --sizes 1000 3116 --sobolev 0 0.1 --epochs 100 --markdown results/plan_network_elbow.md
	$(PY) -m benchmarks.handover --agent $(OUT)/benchmark/agents/RRPassiveShoulder-v0/bc --env RRPassiveShoulder-v0 --m 0,1,2,4 --markdown results/handover_shoulder_bc.md
	$(PY) -m benchmarks.handover --agent $(OUT)/benchmark/agents/RRPassiveShoulder-v0/dagger --env RRPassiveShoulder-v0 --m 0,1,2,4 --markdown results/handover_shoulder_dagger.md
	$(PY) -m benchmarks.handover --agent $(OUT)/benchmark/agents/RRPassiveElbow-v0/bc --env RRPassiveElbow-v0 --m 0,1,4,16,32,63 --markdown results/handover_elbow_bc.md

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
