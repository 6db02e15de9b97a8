# Quick robustness sweep (make run): the quick benchmark's agents and the closed-loop and re-solving experts on the
# first 8 tasks of each held-out suite, two sizes per family (a decade apart), the perturbed optima continued from
# the suites' (and the shoulder's solved cold too).  python -m training.robustness --config quick --benchmark out/benchmark --out out/robustness
name: quick
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
suite_tasks: 8
families:
  mismatch: [0.003, 0.03]        # relative error of every ArmParams field
  obs-noise: [0.001, 0.01]       # std [rad, rad/s]
  action-noise: [0.0003, 0.003]  # std / max_torque (0.12, 1.2 N m)
  delay: [1, 2]                  # control steps
  lag: [0.003, 0.03]             # motor time constant [s]
  push: [0.3, 3]                 # velocity impulse [rad/s]
  start: [0.01, 0.1]             # offset of every start component [rad, rad/s]
agents: null                     # every agent of BENCHMARK/agents/<env>/
all_seeds: false
external: {}                     # your own agents: {name: {env id: path or module:function}}
baselines: [closed-loop-expert, resolving-expert]
seed: 0
cold_references: false           # the elbow's optima continued (a cold elbow solve takes 10-60 s) ...
per_env:
  RRPassiveShoulder-v0: {cold_references: true}   # ... the shoulder's also solved cold (1-3 s)
workers: 2
