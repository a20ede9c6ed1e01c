# PPO hyperparameters for train/ppo.py (rl-zoo3's layout, without its eval'd strings).
# Every key is a keyword argument of stable_baselines3.PPO, except rl-zoo3's four:
#   n_envs       envs of the native batched vector env
#   n_timesteps  training budget in env steps
#   policy       SB3 policy name
#   normalize    VecNormalize: false, true, or a mapping of VecNormalize keyword arguments
# and this project's three:
#   action_limits  episode (default: a ∈ [-1, 1] scaled by each episode's own limits) or
#                  reference (a scaled by the default limits, each episode's clipping it; v1)
#   action_mapping linear (default: the action is a) or logarithmic (the action is
#                  sign(a)(10^(3|a|) - 1)/999: each third of |a| one decade, fine near 0)
#   freeze_normalization_after  env steps after which VecNormalize's statistics stop
#                  updating (default: never; sac.yaml uses it)
# policy_kwargs.activation_fn is a name: tanh, relu, elu, leaky_relu, gelu, silu.
n_envs: 64
n_timesteps: 3.0e6
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: true
  gamma: 0.6
learning_rate: 3.0e-4
n_steps: 256
batch_size: 2048
n_epochs: 10
gamma: 0.6           # a correction acts on the next step's error: a short horizon suffices
gae_lambda: 0.9
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
policy_kwargs:
  log_std_init: -1.0  # σ ≈ 0.37 of the action range: exploration without diverging episodes
  net_arch:
    pi: [64, 64]
    vf: [64, 64]
  activation_fn: tanh
