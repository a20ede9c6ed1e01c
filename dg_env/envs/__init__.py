"""The Gymnasium adapters: the single env, the native vector env, SB3's VecEnv and the weave env."""
