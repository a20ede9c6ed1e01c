# GNSS faults on the highway drive: the receiver's velocity error is white noise (0.1 m/s, as
# the filter assumes) plus a Gauss-Markov error (0.05 m/s RMS, τ = 30 s) that the 9-state
# filter does not model, plus spikes of 3 m/s on 2 % of the samples (multipath). The filter
# gates its updates: an update whose NIS exceeds the χ² 99.9 % quantile (13.8 for y1 and y2)
# is rejected, counted in info["n_rejected"]. Each env then carries its own P (the per-env
# covariance path of dg_env/sim/filter_step.py). tests/sim/test_gnss_faults.py measures the gate
# and the inconsistency the Gauss-Markov error leaves.
extends: highway
description: >-
  Highway drive with GNSS faults: a 0.05 m/s Gauss-Markov velocity error (tau 30 s, not in
  the filter's model), 3 m/s spikes on 2 % of the samples, and a 99.9 % innovation gate.
gnss:
  markov_rms_mps: 0.05
  markov_tau_s: 30.0
  outlier_probability: 0.02
  outlier_mps: 3.0
filter:
  gate_probability: 0.999
  gate_max_consecutive: 5       # a hard gate locks out (tests/sim/test_gnss_faults.py)
