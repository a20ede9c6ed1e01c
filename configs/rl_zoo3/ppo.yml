# PPO hyperparameters for rl-zoo3 (its hyperparams/<algo>.yml layout: one entry per env id, the
# keys are rl-zoo3's own (n_envs, n_timesteps, policy, normalize) and SB3's PPO kwargs).
#
#   python -m rl_zoo3.train --algo ppo --env DirectionalGyro-v1 --gym-packages dg_env \
#       --conf-file configs/rl_zoo3/ppo.yml
#
# Not tuned: a starting point. Episodes are 300 steps of 1 s (scenario "paper"); the paper's
# gains need |a| < 0.6 of the default limits, so the Gaussian policy starts narrow
# (log_std_init -2: σ ≈ 0.14 in action units). One check, seed 0, 1e5 steps with this file:
# ep_rew_mean went from -5.1e4 to -1.1e3 (zero action scores about -1.1e4 per episode, the
# paper's fixed gains about -3.2e2); with log_std_init -3 it first fell, then was at -1.7e4.
# policy_kwargs is a YAML mapping, not a string, so rl-zoo3 passes it to SB3 as is (no eval).
# v1 (the recommended id, three more observation entries: the limits) has the same settings.
DirectionalGyro-v0: &ppo
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    log_std_init: -2.0
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
DirectionalGyro-v1: *ppo
