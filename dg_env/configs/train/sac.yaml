# SAC hyperparameters for train/sac.py (rl-zoo3's layout, without its eval'd strings).
# Every key is a keyword argument of stable_baselines3.SAC, except rl-zoo3's four:
#   n_envs, n_timesteps, policy, normalize (see dg_env/configs/train/ppo.yaml).
# Tried on nominal (seed 0, 200–300k steps): the first set (lr 1e-3, tau 0.02, 2 gradient
# steps, no reward normalization) reached −1 426 (fixed-gain ≈ −300); with reward
# normalization −505 then unstable; this set peaked at −361 at 100k steps, then drifted.
# docs/results.md reports what it gives over three seeds.
n_envs: 8
n_timesteps: 3.0e5
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: true
  gamma: 0.6
learning_rate: 3.0e-4
buffer_size: 300000
learning_starts: 10000
batch_size: 512
gamma: 0.6
tau: 0.005
train_freq: 1
gradient_steps: 1
ent_coef: auto
target_entropy: -9.0   # below SAC's default −dim(A) = −3: the task needs precise, small actions
policy_kwargs:
  log_std_init: -3.0
  net_arch: [64, 64]
  activation_fn: relu
