# PPO hyperparameters of the generalist: python train/ppo.py --scenario randomized-wide
# --env-version 1 --hyperparameters configs/train/ppo-generalist.yaml (rl-zoo3 layout;
# the keys are those of configs/train/ppo.yaml). The specialist's recipe, with more
# envs per rollout (the wide distribution's episodes differ more than nominal's), a budget that
# fits 30 minutes on this machine's two cores, the action in the default limits' units
# (action_limits: reference; each episode's own limits clip it), and a gain-scheduled actor:
# its mean action is K(c) ȳ, linear in the filter's estimate (softly bounded), each torquer's
# gains on its own error and drifts set by a 128 x 128 network from the rest of the
# observation, each in a box, the other gains the paper's (agents/policies.py). It
# scales its inputs itself, so VecNormalize normalizes the reward only. The MLP actor's recipe
# is ppo-generalist-mlp.yaml (docs/results_notes.md compares them).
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
