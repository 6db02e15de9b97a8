# Full robustness sweep: every agent of a benchmark run (every training seed) and the three experts on the first 50
# tasks of each held-out suite, five sizes per family spaced by about 3x, the perturbed optima both continued from
# the suites' and solved cold.  python -m training.robustness --config full --benchmark out/benchmark-full --out out/robustness-full
name: full
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
suite_tasks: 50
families:
  mismatch: [0.001, 0.003, 0.01, 0.03, 0.1]       # relative error of every ArmParams field
  obs-noise: [0.0003, 0.001, 0.003, 0.01, 0.03]   # std [rad, rad/s]
  action-noise: [0.0001, 0.0003, 0.001, 0.003, 0.01]   # std / max_torque (0.04 ... 4 N m)
  delay: [1, 2]                                    # control steps
  lag: [0.001, 0.003, 0.01, 0.03, 0.1]             # motor time constant [s]
  push: [0.1, 0.3, 1, 3, 10]                       # velocity impulse [rad/s]
  start: [0.01, 0.03, 0.1, 0.3, 1]                 # offset of every start component [rad, rad/s]
agents: null
all_seeds: true
external: {}
baselines: [open-loop-expert, closed-loop-expert, resolving-expert]
seed: 0
cold_references: true
workers: 2
