"""The bounds that keep a scenario's model finite (``docs/scenarios.md``, "Limits of a scenario").

Every numeric field of :mod:`dg_env.params` carries a range in its metadata (its YAML key's
unit); the figures shared by several fields, and the limits on a whole episode, are here.
Each is chosen so that every scenario inside all of them has finite observations inside the
observation Box and finite rewards for every action in the action Box
(``tests/scenarios/test_scenario_properties.py`` checks it over the ranges):

- speeds ≤ 300 m/s: |V| / 10 m/s must stay inside the Box's ±100; 300 m/s covers the
  ``aircraft`` scenario's 250 m/s;
- turn rates ≤ 45 deg/s and vehicle accelerations ≤ 100 m/s² (legs and CSV tables);
- step h in [1 ms, 60 s] and 10 ≤ n_steps ≤ 100 000, with the episode's arrays estimated
  before they are allocated (:func:`episode_memory_bytes`) and refused above 256 MiB;
- the positive floors (:data:`MIN_NOISE_RMS_MPS`, …) keep the innovation covariance
  S = H P Hᵀ + R invertible when the prior σ are 0.
"""

from __future__ import annotations

MAX_SPEED_MPS = 300.0
"""Largest vehicle speed [m/s] (vehicle, legs, randomize, CSV)."""
MAX_TURN_RATE_DPS = 45.0
"""Largest heading rate [deg/s] (vehicle, turn legs, the slope of a CSV table's heading)."""
MIN_WEAVE_RATE_DPS = 0.01
"""Smallest weave heading-rate limit [deg/s]: the weave env observes log10(limit ÷ 1 deg/s)
inside its Box's [−2, 2] (below it a weave turns the heading by less than 1° a minute)."""
MIN_ROUTE_REF_M = 1e-3
"""Smallest weave ``route_ref_m`` [m]: the route cost (e / route_ref_m)² stays finite for every
cross-track distance a route can reach (1e-203 m made it −inf on the first step)."""
MIN_TURN_RATE_DPS = 1e-6
"""Smallest |rate| [deg/s] of a 'turn' leg: the leg's closed-form latitude V (sin(ψ + ψ̇τ) − sin ψ)
/ ψ̇ cancels to rounding / ψ̇ (1e-16 V / ψ̇: 1e-6 m at this floor; a 1e-300 deg/s turn became a
0 rad/s one in SI)."""
MAX_VEHICLE_ACCEL_MPS2 = 100.0
"""Largest vehicle acceleration [m/s²] (a speed leg's ΔV / duration, a CSV table's slope)."""
MAX_HEADING_DEG = 360.0
"""|ψ0| bound [deg] (vehicle, randomize)."""
MAX_TABLE_HEADING_DEG = 36_000.0
"""|ψ| bound [deg] of a CSV table's heading column (unwrapped headings: 100 turns)."""
MAX_DURATION_S = 1e6
"""Largest duration [s] of an episode, a leg, an outage, and the last time of a CSV table."""
MIN_DT_S = 1e-3
"""Smallest step h [s]."""
MAX_DT_S = 60.0
"""Largest step h [s]."""
MIN_STEPS = 10
"""Fewest steps in an episode (``dt_s: 1000`` on a 300 s episode was a one-step episode)."""
MAX_STEPS = 100_000
"""Most steps in an episode (the covariance recursion runs once per step at compile time:
about 0.25 ms a step here, 25 s for 100 000 steps)."""
MAX_EPISODE_BYTES = 256 * 2**20
"""Largest estimated memory of an episode's per-step arrays (:func:`episode_memory_bytes`)."""
MAX_GYRO_DPH = 1000.0
"""|systematic| and random RMS bound of a gyro drift [deg/h]."""
MAX_ACCEL_ERROR_MPS2 = 1.0
"""|systematic| and random RMS bound of the accelerometer error [m/s²] (about 100 mg)."""
MIN_MU_PER_S = 1e-6
"""Smallest Gauss-Markov damping μ [1/s] (correlation time 11.6 days)."""
MAX_MU_PER_S = 10.0
"""Largest Gauss-Markov damping μ [1/s]."""
MAX_MU_DT = 10.0
"""Largest μ h (damping × step). Van Loan's block exponential holds e^{+μh} beside e^{−μh}, and
Q_d's relative error grows as about 1e-13 e^{μh}: measured 6e-9 at μh = 10, 1e-4 at 20, 1 at 30
(σ then grew to 1e22 in 10 steps of μ = 9.4 /s, h = 15 s)."""
MIN_NOISE_RMS_MPS = 1e-3
"""Smallest GNSS velocity white noise [m/s]."""
MAX_NOISE_RMS_MPS = 10.0
"""Largest GNSS velocity white noise [m/s]."""
MIN_ACCEL_NOISE_MPS2 = 1e-6
"""Smallest accelerometer-signal white noise [m/s²]."""
MAX_ACCEL_NOISE_MPS2 = 1.0
"""Largest accelerometer-signal white noise [m/s²]."""
MIN_CONTROL_LIMIT = 1e-6
"""Smallest correction limit (deg/s for the torquers, m/s² for the integrator)."""
MAX_RATE_LIMIT_DPS = 10.0
"""Largest torquer rate limit [deg/s]."""
MAX_ACCEL_LIMIT_MPS2 = 10.0
"""Largest integrator correction limit [m/s²]."""
MIN_REF_ARCMIN = 0.01
"""Smallest reference error γ_ref, β_ref of the reward [arcmin]."""
MAX_REF_ARCMIN = 1e4
"""Largest reference error [arcmin]."""
MAX_WEIGHT = 1e6
"""Largest reward weight w_β, w_u."""
MAX_DIVERGENCE_DEG = 90.0
"""Largest divergence limit [deg]."""
MAX_DRIFT_SCALE = 10.0
"""Largest randomized drift scale and mismatch drift factor."""
MAX_PROCEDURAL_LEGS = 16
"""Most legs a randomized episode draws."""
MIN_LIMIT_SCALE = 1e-3
"""Smallest randomized factor on a correction limit."""
MAX_LIMIT_SCALE = 10.0
"""Largest randomized factor on a correction limit."""
MIN_NOISE_SCALE = 0.01
"""Smallest randomized noise scale (× the noise floors above: R stays above 1e-16)."""
MAX_NOISE_SCALE = 100.0
"""Largest randomized noise scale."""

# per-step floats of the arrays computed once per scenario, measured with tracemalloc and
# rounded up: the covariance recursion (P⁻, P⁺, K, S, S⁻¹, σ), gain rows, NIS weights, the
# static observation columns; + the filter's model per step (Φ, Γ, Q_d, L, H and the step
# maps) when the model varies in time; + the truth's own model and offsets under a mismatch
_SHARED_FLOATS = 250
_TIME_VARYING_FLOATS = 1_100
_MISMATCH_FLOATS = 11
_MISMATCH_TIME_VARYING_FLOATS = 700


def episode_memory_bytes(n_steps: int, time_varying: bool, mismatch: bool) -> int:
    """Estimated bytes of the per-step arrays a scenario's episode allocates when compiled.

    Examples
    --------
    >>> round(episode_memory_bytes(300, time_varying=True, mismatch=False) / 2**20, 2)
    3.09
    """
    floats = _SHARED_FLOATS + (_TIME_VARYING_FLOATS if time_varying else 0)
    if mismatch:
        floats += _MISMATCH_FLOATS + (_MISMATCH_TIME_VARYING_FLOATS if time_varying else 0)
    return 8 * floats * n_steps
