# SB3's PPO defaults with VecNormalize's, one env, 1 M steps: the stock settings of
# docs/results_notes.md, for python train/ppo.py --hyperparameters
# configs/train/ppo-stock.yaml. Every algorithm key is left at SB3's default (n_steps
# 2048, batch_size 64, n_epochs 10, gamma 0.99, gae_lambda 0.95, log_std_init 0, net_arch
# [64, 64] tanh, ...). Add action_mapping: logarithmic for the same with fine resolution near 0.
n_envs: 1
n_timesteps: 1.0e6
policy: MlpPolicy
normalize: true
