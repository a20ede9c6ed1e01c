# The azimuth torquer can slew the spin axis by 1 deg/min only: the paper's law
# (k2 γ̂ = 0.2/s · γ̂) saturates while |γ̂| > 5 arcmin, so an initial heading error of ~1 deg
# takes about a minute to remove. The level (X) torquer and the integrator keep the paper's
# wide limits.
extends: paper
description: >-
  Paper scenario with the azimuth (Z) torquer limited to 1 deg/min, where the paper's gains
  saturate.
control_limits:
  omega_z_dps: 0.0166666667     # 1 deg/min
