# The urban scenario's vehicle, with every initial state (systematic drifts and bias included)
# drawn each episode from the filter's prior, as nominal does for paper: the filter is exact, so
# the unconstrained LQG bound and the dual bound apply (docs/optimum.md).
extends: urban
description: >-
  The urban scenario with every initial state drawn from the filter's prior (its exact-filter
  twin): the proven optimum's ground for this vehicle.
instrument:
  gyro_x:
    systematic_truth: prior
  gyro_z:
    systematic_truth: prior
  accelerometer:
    systematic_truth: prior
