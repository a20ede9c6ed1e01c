# The mpc agent (agents/mpc.py): receding-horizon constrained LQ on the filter's estimate,
# solved with OSQP. Read strictly by agents.mpc.load_mpc_config: an unknown key, a wrong type
# or an out-of-range value is an error naming the key and this file; a missing key keeps the
# default of agents.mpc.MPCConfig.
horizon_steps: 30   # H: steps predicted from step k (truncated at the episode's end T); int >= 1
eps_abs: 1.0e-7     # OSQP absolute tolerance; >= 0
eps_rel: 1.0e-7     # OSQP relative tolerance; >= 0, not both zero
max_iter: 10000     # OSQP iteration limit; a solve that reaches it falls back to the clipped
                    # unconstrained (LQG) action, counted in MPCAgent.n_fallbacks; int >= 1
polish: true        # OSQP solution polishing (active-set refinement of the ADMM solution)
