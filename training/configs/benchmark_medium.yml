# Medium benchmark, the ablation of the full one: "invariant" features, no mirrored data, the closed-loop expert as
# DAgger's oracle; 2000 / 1000 demonstrations, 3 seeds, DAgger 4 x 250, PPO 1 M steps (README, 78 min on 2 cores).
# python -m training.benchmark --config medium --out out/benchmark-medium
name: medium
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
seeds: [0, 1, 2]
agents: [bc, dagger, ppo]
baselines: [zero, random, open-loop-expert, closed-loop-expert]
suite_tasks: null
workers: 2
dataset_seed: 0
dataset_episodes: {RRPassiveShoulder-v0: 2000, RRPassiveElbow-v0: 1000}
bc: {hidden: [256, 256, 256], epochs: 300, patience: 30, batch_size: 512, lr: 0.001, feature_kind: invariant, mirror: false}
dagger: {rounds: 4, episodes_per_round: 250, beta0: 0.5, beta_decay: 0.6, finetune_epochs: 60,
         oracle: closed-loop-expert, task_source: dataset}
ppo:
  hyperparams: training/configs/ppo.yml
  timesteps: {RRPassiveShoulder-v0: 1000000, RRPassiveElbow-v0: 1000000}
  eval_freq: 100000
  eval_tasks: 64
  checkpoint_freq: 250000
example_tasks: 2
