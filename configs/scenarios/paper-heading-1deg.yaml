# The paper's degraded case: heading near north, so V_E and with it the term −V_E γ in y2 vanish.
extends: paper
description: Paper scenario at heading 1 deg (V_E ≈ 0.35 m/s), where heading is barely observable.
vehicle:
  heading_deg: 1.0
