# The paper's simulation (legend of Fig. 4): one realization of the systematic errors, fixed at
# the stated values in every episode. Values the paper does not give are marked "not in paper"
# and were chosen for this project; see docs/model.md, "Parameters of the paper scenario".
description: >-
  Paper, Fig. 4: latitude 60 deg, heading 45 deg, 20 m/s, systematic drifts 0.2 deg/h and
  accelerometer bias 0.001 m/s² fixed at their values in every episode.
vehicle:
  latitude_deg: 60.0
  heading_deg: 45.0
  speed_mps: 20.0
  turn_rate_dps: 0.0
instrument:
  gyro_x:
    systematic_dph: 0.2          # omdxc
    systematic_truth: fixed
    random_rms_dph: 0.1          # SKOomdx
    random_mu_per_s: 0.01        # not in paper
  gyro_z:
    systematic_dph: 0.2          # omdzc
    systematic_truth: fixed
    random_rms_dph: 0.1          # SKOomdz
    random_mu_per_s: 0.01        # not in paper
  accelerometer:
    systematic_mps2: 0.001       # dac
    systematic_truth: fixed
    random_rms_mps2: 1.0e-4      # SKOda
    random_mu_per_s: 0.01        # not in paper
  accel_noise_rms_mps2: 1.0e-4   # white noise of y1 per sample; not in paper
gnss:
  velocity_noise_rms_mps: 0.1    # SKOsns
initial_errors:                  # truth ~ N(0, σ²), filter x̂0 = 0, P0 = σ²; not in paper
  tilt_arcmin: 1.0
  heading_deg: 1.0
  velocity_mps: 0.03
control_limits:                  # wide: the paper's gains never saturate here
  omega_x_dps: 1.0
  omega_z_dps: 1.0
  accel_mps2: 0.1
reward:
  heading_ref_arcmin: 10.0
  tilt_ref_arcmin: 10.0
  tilt_weight: 1.0
  action_weight: 0.01
episode:
  dt_s: 1.0                      # h
  duration_s: 300.0              # Fig. 4 time axis
  divergence_limit_deg: 10.0
