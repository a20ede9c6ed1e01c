# Motorway: fast, nearly straight, gentle curves and a slow-down.
extends: paper
description: >-
  Highway drive, 300 s at 25-33 m/s: two gentle 20 deg curves at 0.5 deg/s and a speed
  change; otherwise the paper's instrument.
vehicle:
  heading_deg: 45.0
  speed_mps: 30.0
trajectory:
  legs:
    - {kind: straight, duration_s: 60}
    - {kind: turn, duration_s: 40, turn_rate_dps: 0.5}     # 20 deg curve
    - {kind: straight, duration_s: 50}
    - {kind: speed, duration_s: 20, speed_mps: 25}         # traffic
    - {kind: turn, duration_s: 40, turn_rate_dps: -0.5}
    - {kind: speed, duration_s: 20, speed_mps: 33}
    # then straight on to the end of the episode
