# Residual PPO (python -m training.learners.ppo --base-agent DIR --hyperparams training/configs/ppo_residual.yml; the
# benchmark's ppo-residual on its plan-library agent): the policy's action is added to the base agent's, its action
# head starts at zero.  As training/configs/ppo.yml except: the residual's torque range is 1 % of max_torque
# (ActionScale 0.01: 4 N m of 400 N m; the plan library's torques are tens of N m), its exploration small
# (log_std_init -4: sigma 0.018 of that range, 0.07 N m) and its learning rate 3e-5, so that exploring does not
# undo the base's precision (with sigma 0.14 of the range, or 3e-4 / 1e-4, PPO drove the plan library's held-out
# success from 94 to 77 % on the elbow and from 100 to 92 % on the shoulder within 300 000 steps); no potential
# shaping (the base already reaches the target: the reward is the energy and the terminal error).  The benchmark
# adds a critic warm-up (value function only) of 100 000 steps.

RRPassiveShoulder-v0:
  n_envs: 64
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 128
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-4.0)"
  env_wrapper:
    - training.wrappers.ShapedReward:
        energy_scale: 0.01
        terminal: log
        terminal_weight: 1.0
        success_bonus: 2.0
        shaping_weight: 0.0
        gamma: 0.99
    - training.wrappers.ActionScale:
        scale: 0.01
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
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-4.0)"
  env_wrapper:
    - training.wrappers.ShapedReward:
        energy_scale: 0.0001
        terminal: log
        terminal_weight: 1.0
        success_bonus: 2.0
        shaping_weight: 0.0
        gamma: 0.99
    - training.wrappers.ActionScale:
        scale: 0.01
    - training.wrappers.FeatureObservation:
        kind: invariant
