# SAC hyperparameters for train/sac.py (rl-zoo3's layout, without its eval'd strings).
# Every key is a keyword argument of stable_baselines3.SAC, except rl-zoo3's four
#   (n_envs, n_timesteps, policy, normalize: see configs/train/ppo.yaml) and this
#   project's freeze_normalization_after (the env steps after which VecNormalize stops updating).
# A linear actor on the filter's estimate alone (observation entries 0-8, normalized): the
# class of the fixed-gain and steady-state LQG laws. With the whole observation as input, the
# policy learned near-LQG gains but, at each episode's first step (where the log-sigma and
# k/T entries sit at their prior values, far from the rest), a full-range correction: 78 of
# tilt cost against lqg's 0.4 (docs/results_notes.md, "Off-policy baselines"). No reward
# normalization: the uniform warm-up's diverging episodes would inflate its return std.
n_envs: 8
n_timesteps: 2.0e5
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: false
learning_rate: lin_1.0e-3  # linear from 1e-3 to 0: at a constant 1e-3 seed 0 peaked at +41.8
                           # over fixed-gain at 150 k steps and fell to -120.8 by 300 k
buffer_size: 300000
learning_starts: 2000
batch_size: 256
gamma: 0.6           # as PPO's: a correction acts on the next step's error
tau: 0.005
train_freq: 1
gradient_steps: 2    # per vector step of 8 envs: one gradient step per 4 env steps
ent_coef: auto_0.01  # alpha starts at 0.01, not SAC's 1
target_entropy: -3.0 # SAC's default -dim(A): at -9 (sigma ~0.012 before tanh) the actor learned
                     # constant offsets the critic could not see; -3 explores with sigma ~0.09
freeze_normalization_after: 10000  # VecNormalize's statistics fixed from then on: while they
                     # moved, the linear actor's gains (weight / running sigma) grew 1.4x as
                     # the errors' sigma shrank (docs/results_notes.md, "Off-policy baselines")
policy_kwargs:
  net_arch:
    pi: []           # linear actor (mean and log-std), then tanh
    qf: [256, 256]
  activation_fn: relu
  features_extractor_class: observation_subset
  features_extractor_kwargs:
    indices: [0, 1, 2, 3, 4, 5, 6, 7, 8]
