# PPO hyperparameters for train/ppo_weave.py: the four-action weave env on weave-randomized.
# ppo.yaml's recipe, except the horizon, the budget and the annealed learning rate. A weave pays
# off tens of steps later (the filter's σ_γ falls while the vehicle is off its route), which
# γ = 0.6 (a horizon of about 2.5 steps) cannot see; γ = 0.98 is a horizon of about 50 steps.
# Of γ = 0.95, 0.98, 0.99 and 0.995, and 5 M or 10 M steps, this did best on the held-out
# seeds (docs/weave_notes.md has every trial).
n_envs: 64
n_timesteps: 1.0e7
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: true
  gamma: 0.98
learning_rate: lin_3.0e-4
n_steps: 256
batch_size: 2048
n_epochs: 10
gamma: 0.98
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
policy_kwargs:
  log_std_init: -1.0
  net_arch:
    pi: [64, 64]
    vf: [64, 64]
  activation_fn: tanh
