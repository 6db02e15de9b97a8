# Quick benchmark (make run): one seed, small datasets and budgets; the held-out suites in full (200 tasks each).
# The plan library adds 1000 / 3000 tasks solved by continuation to the 300 / 120 demonstrations; residual PPO
# (300 000 steps) corrects it and the plan network learns its entries; every learned agent also gets its handover curve.
# python -m training.benchmark --config quick --out out/benchmark
name: quick
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
seeds: [0]
agents: [bc, dagger, dart, ppo, plan-library, plan-network, ppo-residual]
baselines: [zero, random, open-loop-expert, closed-loop-expert]
suite_tasks: null            # all 200 tasks of each held-out suite
workers: 2
dataset_seed: 0
dataset_episodes: {RRPassiveShoulder-v0: 300, RRPassiveElbow-v0: 120}
bc: {hidden: [256, 256, 256], epochs: 150, patience: 30, batch_size: 512, lr: 0.001, feature_kind: terminal, mirror: true,
     select_tasks: 100}
dagger: {rounds: 3, episodes_per_round: 150, beta0: 0.5, beta_decay: 0.5, finetune_epochs: 60, select_tasks: 100,
         oracle: resolving-expert, task_source: dataset}
ppo_residual:                # PPO from the plan-library agent of the same seed (training/configs/ppo_residual.yml)
  timesteps: {RRPassiveShoulder-v0: 300000, RRPassiveElbow-v0: 300000}
  critic_warmup: 100000
  eval_freq: 50000
  eval_tasks: 64
  checkpoint_freq: 100000
plan_library: {extra_tasks: 1000}
dart: {select_tasks: 100, finetune_epochs: 60}   # noise-injected expert rollouts (training.benchmark.learners.DART_DEFAULTS)
plan_network: {epochs: 100}   # fitted to the plan library's entries of the same seed
per_env:
  RRPassiveElbow-v0:
    dagger: {rounds: 2, episodes_per_round: 100}
    dart: {episodes_per_round: 100}
    plan_library: {extra_tasks: 3000}
ppo:
  hyperparams: training/configs/ppo.yml
  timesteps: {RRPassiveShoulder-v0: 300000, RRPassiveElbow-v0: 300000}
  eval_freq: 50000
  eval_tasks: 64
  checkpoint_freq: 100000
example_tasks: 1
