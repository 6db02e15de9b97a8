# SAC (or TD3: the same entries with --algo td3 and without ent_coef) in rl-zoo3's format, on the learning reward
# and action scale of ppo.yml; a starting point, not tuned.  With rl-zoo3 (not a dependency):
#   python -m rl_zoo3.train --algo sac --env RRPassiveShoulder-v0 --gym-packages rr_env \
#       --conf-file training/configs/sac.yml -f logs
#   python -m training.evaluate --agent logs/sac/RRPassiveShoulder-v0_1 --out sac.json
# The env's own reward (a terminal penalty of ~1e6 for a miss) is not a learning reward: without ShapedReward a
# plain SAC learns worse than zero torque.  ActionScale keeps exploration below the torques that overspeed;
# the evaluator replays the same wrappers from the run directory (nothing is copied by hand).

RRPassiveShoulder-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_wrapper:
    - training.wrappers.ShapedReward:
        energy_scale: 0.01
        terminal: log
        terminal_weight: 1.0
        success_bonus: 2.0
        shaping_weight: 1.0
        gamma: 0.99
    - training.wrappers.ActionScale:
        scale: 0.05
    - training.wrappers.FeatureObservation:
        kind: invariant

RRPassiveElbow-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_wrapper:
    - training.wrappers.ShapedReward:
        energy_scale: 0.0001
        terminal: log
        terminal_weight: 1.0
        success_bonus: 2.0
        shaping_weight: 1.0
        gamma: 0.99
    - training.wrappers.ActionScale:
        scale: 0.5
    - training.wrappers.FeatureObservation:
        kind: invariant
