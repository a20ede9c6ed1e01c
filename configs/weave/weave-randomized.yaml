# The weave policies' training distribution: straight routes on every heading (half of them
# within 5 deg of 0 or 180 deg, where weaving pays), speeds 5-30 m/s, and the errors drawn from
# the filter's prior (nominal). The two test scenarios (paper's fixed errors at 1 and 179 deg,
# 20 m/s) are not draws of it.
extends: nominal
description: >-
  Weave training distribution: straight routes on any heading (half within 5 deg of 0 or
  180 deg), 5-30 m/s, errors from the filter's prior, heading rate up to 3 deg/s.
randomize:
  heading_deg: [0.0, 360.0]
  speed_mps: [5.0, 30.0]
  heading_axis_probability: 0.5
  heading_axis_width_deg: 5.0
  trajectory:
    legs: [1, 1]
    turn_probability: 0.0
    speed_probability: 0.0
    stop_probability: 0.0
weave:
  heading_rate_limit_dps: 3.0
  route_ref_m: 50.0
  route_weight: 1.0
