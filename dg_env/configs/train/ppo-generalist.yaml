# PPO hyperparameters of the generalist: python train/ppo.py --scenario randomized-wide
# --env-version 1 --hyperparameters dg_env/configs/train/ppo-generalist.yaml (rl-zoo3 layout;
# the keys are those of dg_env/configs/train/ppo.yaml). The specialist's recipe, with more
# envs per rollout (the wide distribution's episodes differ more than nominal's), a wider
# network, a budget that fits 30 minutes on this machine's two cores, and the action in the
# default limits' units (action_limits: reference; each episode's own limits clip it), so
# that one correction law serves every drawn limit instead of one rescaled by 1/u_max for each.
n_envs: 128
n_timesteps: 1.0e7
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: true
  gamma: 0.6
learning_rate: 3.0e-4
n_steps: 256
batch_size: 4096
n_epochs: 10
gamma: 0.6
gae_lambda: 0.9
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
action_limits: reference
policy_kwargs:
  log_std_init: -1.0
  net_arch:
    pi: [128, 128]
    vf: [128, 128]
  activation_fn: tanh
