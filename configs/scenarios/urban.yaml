# City driving: four 90 deg turns at intersections, a red light (brake, stand, pull away) and
# speed changes. Heading changes make V_E vary, which makes γ observable (docs/model.md,
# Observability): σ_γ after the turns falls below the straight `paper` run's floor.
extends: paper
description: >-
  Urban drive, 300 s: 10-14 m/s, four 90 deg turns at 9 deg/s, a 20 s stop at a red light,
  speed changes, a 30 s GNSS outage in a tunnel; otherwise the paper's instrument.
vehicle:
  heading_deg: 45.0
  speed_mps: 12.0
trajectory:
  legs:
    - {kind: straight, duration_s: 40}
    - {kind: turn, duration_s: 10, turn_rate_dps: 9.0}     # right turn, 90 deg
    - {kind: straight, duration_s: 30}
    - {kind: speed, duration_s: 6, speed_mps: 0}           # brake for a red light
    - {kind: stop, duration_s: 20}                         # V = 0: V_E = 0, γ unobservable
    - {kind: speed, duration_s: 8, speed_mps: 14}
    - {kind: straight, duration_s: 30}
    - {kind: turn, duration_s: 10, turn_rate_dps: -9.0}    # left turn
    - {kind: straight, duration_s: 40}
    - {kind: turn, duration_s: 10, turn_rate_dps: -9.0}
    - {kind: speed, duration_s: 5, speed_mps: 10}
    - {kind: straight, duration_s: 40}
    - {kind: turn, duration_s: 10, turn_rate_dps: 9.0}
    # then straight on to the end of the episode
gnss:
  outages:
    - {start_s: 160, duration_s: 30}                     # tunnel: no y2 update, obs[23] = 0
