# The truth is not the filter's model (dg_env/physics/mismatch.py): gyro drifts twice what the filter
# assumes (systematic values and Gauss-Markov RMS, X and Z), and a 0.5 % torquer scale-factor
# error on the compensated trihedron rates (ε ω_ζ ≈ 0.065 deg/h on γ̇ at 60 deg). The filter's
# NEES leaves its band (about 19.5 against χ²(9)'s 9): that is the point; tests/scenarios/test_scenario_suite.py
# measures it. The third mismatch, `vehicle_acceleration_sensed: true` (a_N − a_E γ in y1), is
# left off here: on this highway's curves a_N reaches 0.26 m/s², which the filter reads as a
# 1.5 deg tilt, and the paper's loop then loses γ by about 19 deg RMS (measured in the tests).
extends: highway
description: >-
  Highway drive with a mismatched truth: gyro drifts 2x the filter's and a 0.5 % torquer
  scale-factor error on the trihedron-rate compensation.
mismatch:
  drift_factor: 2.0
  gyro_scale_factor_ppm: 5000
  vehicle_acceleration_sensed: false
