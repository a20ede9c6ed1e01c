"""The bundled training hyperparameter files the training tests read (one list for both files)."""

from dg_env.files.package_data import TRAIN_CONFIG_DIR

PPO_YAML = TRAIN_CONFIG_DIR / "ppo.yaml"
SAC_YAML = TRAIN_CONFIG_DIR / "sac.yaml"
TD3_YAML = TRAIN_CONFIG_DIR / "td3.yaml"
GENERALIST_YAML = TRAIN_CONFIG_DIR / "ppo-generalist.yaml"
GENERALIST_MLP_YAML = TRAIN_CONFIG_DIR / "ppo-generalist-mlp.yaml"
