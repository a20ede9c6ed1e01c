# The torquer-limited scenario's vehicle, with every initial state (systematic drifts and bias included)
# drawn each episode from the filter's prior, as nominal does for paper: the filter is exact, so
# the unconstrained LQG bound and the dual bound apply (docs/optimum.md).
extends: torquer-limited
description: >-
  The torquer-limited scenario with every initial state drawn from the filter's prior (its exact-filter
  twin): the proven optimum's ground for this vehicle.
instrument:
  gyro_x:
    systematic_truth: prior
  gyro_z:
    systematic_truth: prior
  accelerometer:
    systematic_truth: prior
