# SAC hyperparameters for train/sac.py (rl-zoo3's layout, without its eval'd strings).
# Every key is a keyword argument of stable_baselines3.SAC, except rl-zoo3's four:
#   n_envs, n_timesteps, policy, normalize (see configs/train/ppo.yaml).
n_envs: 16
n_timesteps: 3.0e5
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: false
learning_rate: 1.0e-3
buffer_size: 300000
learning_starts: 5000
batch_size: 256
gamma: 0.6
tau: 0.02
train_freq: 1
gradient_steps: 2
ent_coef: auto
policy_kwargs:
  log_std_init: -2.0
  net_arch: [64, 64]
  activation_fn: relu
