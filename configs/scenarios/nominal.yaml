# The paper's parameters with every initial state, systematic ones included, drawn from the
# filter's own prior N(0, P0): the filter's model is exactly right, so KF + LQG is the optimum.
extends: paper
description: >-
  Paper parameters, every initial state (systematic drifts and bias included) drawn each
  episode from the filter's prior: the fair ground for judging learned control.
instrument:
  gyro_x:
    systematic_truth: prior
  gyro_z:
    systematic_truth: prior
  accelerometer:
    systematic_truth: prior
