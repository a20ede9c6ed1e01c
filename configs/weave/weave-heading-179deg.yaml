# The paper's near-south case (paper-heading-179deg) with the weave of weave-heading-1deg.
extends: weave-heading-1deg.yaml
description: >-
  Paper scenario at heading 179 deg with a fourth action: a heading rate of up to 3 deg/s away
  from the straight route, the cross-track distance costing (e / 50 m)² per step.
vehicle:
  heading_deg: 179.0
