# Full benchmark (the README's table): 3 seeds per learned agent, 2000 / 1000 demonstrations, BC on the "terminal"
# features with mirrored data and weights chosen by validation rollouts, DAgger with the re-solving oracle (3 rounds
# of 250 episodes, started from the BC agent of the same seed, the round chosen by validation rollouts), PPO 2 M
# steps per env and seed, the plan library (4000 / 8000 continued tasks), residual PPO 1 M steps on it, the plan
# network fitted to its entries, the neural plan fitted to each env's branch atlas (training.atlas: the defaults),
# and the handover curve of every learned agent.  About 3 hours on 2 cores (docs/benchmark.md).
# python -m training.benchmark --config full --out out/benchmark-full [--ray-address auto]
name: full
envs: [RRPassiveShoulder-v0, RRPassiveElbow-v0]
seeds: [0, 1, 2]
agents: [bc, dagger, dart, ppo, plan-library, plan-network, ppo-residual, neural-plan]
baselines: [zero, random, open-loop-expert, closed-loop-expert, resolving-expert]
suite_tasks: null
workers: 2
dataset_seed: 0
dataset_episodes: {RRPassiveShoulder-v0: 2000, RRPassiveElbow-v0: 1000}
bc: {hidden: [256, 256, 256], epochs: 300, patience: 30, batch_size: 512, lr: 0.001, feature_kind: terminal, mirror: true,
     select_tasks: 100}       # weights chosen by rollout success on 100 validation tasks (every 10 epochs)
dagger: {rounds: 3, episodes_per_round: 250, beta0: 0.5, beta_decay: 0.6, finetune_epochs: 25,
         oracle: resolving-expert, task_source: dataset, select_tasks: 100}
ppo:
  hyperparams: training/configs/ppo.yml
  timesteps: {RRPassiveShoulder-v0: 2000000, RRPassiveElbow-v0: 2000000}
  eval_freq: 200000
  eval_tasks: 64
  checkpoint_freq: 500000
ppo_residual:                # PPO from the plan-library agent of the same seed (training/configs/ppo_residual.yml)
  timesteps: {RRPassiveShoulder-v0: 1000000, RRPassiveElbow-v0: 1000000}
  critic_warmup: 100000
  eval_freq: 100000
  eval_tasks: 64
  checkpoint_freq: 500000
plan_library: {extra_tasks: 4000}
dart: {rounds: 3, episodes_per_round: 250, select_tasks: 100, finetune_epochs: 25}   # noise-injected expert rollouts
plan_network: {epochs: 150}   # fitted to the plan library's entries of the same seed
per_env:
  RRPassiveElbow-v0:
    plan_library: {extra_tasks: 8000}
  RRPassiveShoulder-v0:       # no neural plan yet: measured outside over 3 seeds, ~24 min a seed (results/neural_plan_shoulder_seed*.md), 96-100 % at J/J* 1.18-1.26
    agents: [bc, dagger, dart, ppo, plan-library, plan-network, ppo-residual]
    atlas: {rounds: 1}
example_tasks: 2
