# TD3 hyperparameters for train/td3_weave.py: the off-policy baseline on the four-action weave
# env (weave-randomized). td3.yaml's recipe (rl-zoo3's layout; noise_type/noise_std is Gaussian
# exploration noise on each of the four action entries), except the horizon: a weave pays off
# tens of steps later, so γ = 0.98 as in ppo-weave.yaml, and a budget that trains in about 20
# minutes on this machine.
n_envs: 8
n_timesteps: 6.0e5
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: false
learning_rate: 1.0e-3
buffer_size: 300000
learning_starts: 1000
batch_size: 256
gamma: 0.98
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
