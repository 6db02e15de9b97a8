# PPO hyperparameters in rl-zoo3's format (one entry per env id). Read by `python -m training.learners.ppo` (native batched
# vector env) and accepted as is by rl-zoo3 (single envs + DummyVecEnv):
#   python -m rl_zoo3.train --algo ppo --env RRPassiveShoulder-v0 --gym-packages rr_env \
#       --conf-file training/configs/ppo.yml
# env_wrapper: Gymnasium wrappers of training.wrappers (their VecEnv forms on the native vector env):
#   ShapedReward  - the learning reward (energy scaled, log terminal term, success bonus, potential-based shaping
#                   with the potential zero at the end: the optimal policy is unchanged). gamma = PPO's gamma.
#   ActionScale   - the policy's [-1, 1] mapped to a torque range below the env's max_torque (400 N m), so that
#                   exploration does not overspeed; the env, its max_torque and its success test are unchanged.
#   FeatureObservation - the env's observation plus angle / velocity errors to the target.

RRPassiveShoulder-v0:
  n_envs: 64
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 128
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"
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
  n_envs: 64
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 128
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"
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
