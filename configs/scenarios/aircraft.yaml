# Light aircraft: take-off speed to cruise, then a standard-rate (3 deg/s) 180 deg turn. The
# filter's model is the paper's (no vehicle acceleration in y1: that is the mismatch scenario's
# business). Latitude integrates φ̇ = V_N / R: about 0.5 deg over the episode.
extends: paper
description: >-
  Aircraft, 300 s at 100-250 m/s: accelerating climb-out, cruise, a 180 deg standard-rate
  turn; otherwise the paper's instrument.
vehicle:
  heading_deg: 45.0
  speed_mps: 100.0
trajectory:
  legs:
    - {kind: speed, duration_s: 90, speed_mps: 250}
    - {kind: straight, duration_s: 60}
    - {kind: turn, duration_s: 60, turn_rate_dps: 3.0}     # standard-rate turn, 180 deg
    # then straight on to the end of the episode
