# The generalist's training distribution (dg_env/sim/randomize.py has every distribution): straight
# runs at latitudes 0-85 deg and speeds 0-250 m/s, a quarter of the headings within 5 deg of
# 0 or 180 deg (where the heading error is barely observable), one stop in ten, gyro drifts
# x0.5-10, noises x0.5-2, each correction limit x0.01-3 (log-uniform: torquer-limited's
# 1 deg/min is x0.017), a GNSS outage of 10-120 s in one episode of three, and in one of five
# the filter keeps the nominal drift and noise levels (a model mismatch). No bundled scenario
# is a draw of it: their trajectories turn and change speed, their outages and faults follow
# other schedules. Use it with the v1 observation (the limits observed: DirectionalGyro-v1).
extends: nominal
description: >-
  Wide domain randomization for a generalist: latitude 0-85 deg, speed 0-250 m/s with stops,
  headings with extra mass near 0 and 180 deg, drifts x0.5-10, noises x0.5-2, correction
  limits x0.01-3, random GNSS outages, and episodes whose filter keeps the nominal levels.
randomize:
  latitude_deg: [0.0, 85.0]
  heading_deg: [0.0, 360.0]
  speed_mps: [0.0, 250.0]
  drift_scale: [0.5, 10.0]
  noise_scale: [0.5, 2.0]
  filter_knows_levels: true
  mismatch_probability: 0.2
  stop_probability: 0.1
  heading_axis_probability: 0.25
  heading_axis_width_deg: 5.0
  control_limit_scale: [0.01, 3.0]
  outage_probability: 0.33
  outage_duration_s: [10.0, 120.0]
  trajectory:
    legs: [1, 6]
    leg_duration_s: [20.0, 150.0]
    turn_probability: 0.4
    speed_probability: 0.3
    stop_probability: 0.1
    turn_rate_dps: [0.5, 3.0]
    max_accel_mps2: 2.0
