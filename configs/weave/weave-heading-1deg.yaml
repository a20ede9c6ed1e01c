# The paper's near-north case with weaving allowed: the route is the straight run at 1 deg, and
# the vehicle may leave it at up to 3 deg/s (a ship's or a UAV's comfortable turn rate) to
# create the east velocity that makes the heading error observable. Each 50 m off the route
# costs as much per step as a 10 arcmin heading error.
extends: paper-heading-1deg
description: >-
  Paper scenario at heading 1 deg with a fourth action: a heading rate of up to 3 deg/s away
  from the straight route, the cross-track distance costing (e / 50 m)² per step.
randomize:
  trajectory:
    legs: [1, 1]
    turn_probability: 0.0
    speed_probability: 0.0
    stop_probability: 0.0
weave:
  heading_rate_limit_dps: 3.0
  route_ref_m: 50.0
  route_weight: 1.0
