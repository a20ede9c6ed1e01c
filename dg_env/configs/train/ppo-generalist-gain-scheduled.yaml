# The generalist's recipe (ppo-generalist.yaml) with a gain-scheduled actor in place of the
# MLP: python train/ppo.py --scenario randomized-wide --env-version 1 --hyperparameters
# dg_env/configs/train/ppo-generalist-gain-scheduled.yaml. The policy's mean action is
# (K_0 + ΔK(c)) ȳ: linear in the filter's estimate (softly bounded), the paper's gains K_0
# plus gains that a 128 x 128 network sets from the rest of the observation; the integrator
# correction keeps the paper's law (dg_env/agents/policies.py). It scales its inputs itself,
# so VecNormalize normalizes the reward only. A candidate, not yet the results page's
# recipe: docs/results_notes.md has what it gave.
n_envs: 128
n_timesteps: 1.0e7
policy: GainScheduledPolicy
normalize:
  norm_obs: false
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
