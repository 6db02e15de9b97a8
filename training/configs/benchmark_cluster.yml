# Cluster benchmark: the full configuration at the data scale the experiments call for, sized for a Ray cluster
# (docs/benchmark.md, "Configurations and results").  Five seeds; 4000 elbow demonstrations (BC's error falls with
# the number of demonstrations: results/bc_data_scale_elbow.md, results/bc_data_scale_elbow_large.md); the plan
# library with 16000 / 32000 continued tasks per seed (its success rises with its entries:
# results/plan_library_elbow.md), the plan network on them; DAgger and DART with 4 / 3 rounds of 500 episodes;
# PPO 5 M steps and residual PPO 2 M steps per env and seed.  About 20 core-hours of jobs; with 32 jobs in flight
# about 1-1.5 hours on a 32-CPU Ray cluster, its longest chain (elbow dataset -> plan library -> residual PPO) about
# 45 minutes (estimated from the full configuration's per-job times, not run here; docs/benchmark.md).
# python -m training.benchmark --config cluster --out out/benchmark-cluster --ray-address auto
name: cluster
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
seeds: [0, 1, 2, 3, 4]
agents: [bc, dagger, dart, ppo, plan-library, plan-network, ppo-residual, neural-plan]
baselines: [zero, random, open-loop-expert, closed-loop-expert, resolving-expert]
suite_tasks: null
workers: 32
dataset_seed: 0
dataset_episodes: {RRPassiveShoulder-v0: 4000, RRPassiveElbow-v0: 4000}
bc: {hidden: [256, 256, 256], epochs: 300, patience: 30, batch_size: 512, lr: 0.001, feature_kind: terminal, mirror: true,
     select_tasks: 100}
dagger: {rounds: 4, episodes_per_round: 500, beta0: 0.5, beta_decay: 0.6, finetune_epochs: 25,
         oracle: resolving-expert, task_source: dataset, select_tasks: 100}
ppo:
  hyperparams: training/configs/ppo.yml
  timesteps: {RRPassiveShoulder-v0: 5000000, RRPassiveElbow-v0: 5000000}
  eval_freq: 250000
  eval_tasks: 64
  checkpoint_freq: 500000
ppo_residual:
  timesteps: {RRPassiveShoulder-v0: 2000000, RRPassiveElbow-v0: 2000000}
  critic_warmup: 100000
  eval_freq: 200000
  eval_tasks: 64
  checkpoint_freq: 500000
plan_library: {extra_tasks: 16000}
dart: {rounds: 3, episodes_per_round: 500, select_tasks: 100, finetune_epochs: 25}
plan_network: {epochs: 150}
per_env:
  RRPassiveElbow-v0:
    plan_library: {extra_tasks: 32000}
  RRPassiveShoulder-v0:       # no neural plan yet (the full configuration's comment)
    agents: [bc, dagger, dart, ppo, plan-library, plan-network, ppo-residual]
    atlas: {rounds: 1}
example_tasks: 2
