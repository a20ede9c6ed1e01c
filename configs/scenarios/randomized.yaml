# Domain randomization (dg_env/sim/randomize.py): every episode draws its latitude, heading, speed,
# drift scale and noise scale uniformly from these ranges, from the env's own generator.
# Straight constant-speed runs; every systematic error drawn from the filter's prior (as in
# `nominal`), and the filter knows the drawn values, so its model is exactly right (NEES/NIS
# in their bands: tests/sim/test_randomization.py). Each env has its own matrices and its own P.
extends: nominal
description: >-
  Domain randomization: latitude 0-75 deg, heading 0-360 deg, speed 5-40 m/s, gyro drifts
  x0.5-3, measurement noises x0.5-2, drawn each episode; straight runs; the filter knows them.
randomize:
  latitude_deg: [0.0, 75.0]
  heading_deg: [0.0, 360.0]
  speed_mps: [5.0, 40.0]
  drift_scale: [0.5, 3.0]
  noise_scale: [0.5, 2.0]
  filter_knows_levels: true
