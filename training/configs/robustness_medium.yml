# Medium robustness sweep: the full configuration's sizes on the first 20 tasks of each held-out suite, the first
# seed's agents and the three experts, the perturbed optima continued from the suites' and solved cold; about 40
# minutes on 2 cores for the quick benchmark's agents (results/robustness_medium.md).
# python -m training.robustness --config medium --benchmark out/benchmark --out out/robustness-medium
name: medium
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
suite_tasks: 20
families:
  mismatch: [0.001, 0.003, 0.01, 0.03, 0.1]       # relative error of every ArmParams field
  obs-noise: [0.0003, 0.001, 0.003, 0.01, 0.03]   # std [rad, rad/s]
  action-noise: [0.0001, 0.0003, 0.001, 0.003, 0.01]   # std / max_torque (0.04 ... 4 N m)
  delay: [1, 2]                                    # control steps
  lag: [0.001, 0.003, 0.01, 0.03, 0.1]             # motor time constant [s]
  push: [0.1, 0.3, 1, 3, 10]                       # velocity impulse [rad/s]
  start: [0.01, 0.03, 0.1, 0.3]                    # offset of every start component [rad, rad/s]
per_env:                   # (the elbow's box optima from starts 1 rad and 1 rad/s off take minutes each: full config)
  RRPassiveShoulder-v0: {families: {start: [0.01, 0.03, 0.1, 0.3, 1]}}
agents: null
all_seeds: false
external: {}
baselines: [open-loop-expert, closed-loop-expert, resolving-expert]
seed: 0
cold_references: true      # beside the continuation (a cold solve: 1-3 s a shoulder task, 5-10 s an elbow one)
workers: 2
