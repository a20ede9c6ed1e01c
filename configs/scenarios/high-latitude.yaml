# Near the pole: the horizontal Earth rate U cos φ that couples γ into β (−ω_η γ) is 2.9 times
# smaller at 80 deg than at 60 deg, and the trihedron rate ω_ζ larger.
extends: paper
description: Paper scenario at latitude 80 deg (U cos φ = 0.35 U), straight run.
vehicle:
  latitude_deg: 80.0
