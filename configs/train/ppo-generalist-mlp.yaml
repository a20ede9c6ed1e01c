# The generalist's earlier recipe, with an MLP actor: python train/ppo.py --scenario
# randomized-wide --env-version 1 --hyperparameters configs/train/ppo-generalist-mlp.yaml.
# It is ppo-generalist.yaml with SB3's MlpPolicy (128 x 128, tanh) in place of the
# gain-scheduled actor, and VecNormalize normalizing the observation too. docs/results_notes.md
# has what it gave against the gain-scheduled recipe.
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
