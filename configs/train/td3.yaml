# TD3 hyperparameters for train/td3.py (rl-zoo3's layout, without its eval'd strings).
# Every key is a keyword argument of stable_baselines3.TD3, except rl-zoo3's six:
#   n_envs, n_timesteps, policy, normalize (see configs/train/ppo.yaml), and
#   noise_type/noise_std: Gaussian exploration noise on each action entry.
# No reward normalization: the uniform warm-up's diverging episodes would inflate its
# running return std, and the reward is already O(1) a step near the optimum.
n_envs: 8
n_timesteps: 3.0e5
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: false
learning_rate: 1.0e-3
buffer_size: 300000
learning_starts: 1000
batch_size: 256
gamma: 0.6
tau: 0.005
train_freq: 1
gradient_steps: 4
policy_delay: 2
target_policy_noise: 0.05
target_noise_clip: 0.1
noise_type: normal
noise_std: 0.05
policy_kwargs:
  net_arch: [64, 64]
  activation_fn: relu
