# The paper's rough-gyro case: systematic drifts raised to 2 deg/h (P0 follows: (2 deg/h)²).
extends: paper
description: Paper scenario with systematic gyro drifts of 2 deg/h about X and Z.
instrument:
  gyro_x:
    systematic_dph: 2.0
  gyro_z:
    systematic_dph: 2.0
