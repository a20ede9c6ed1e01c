# The results the paper reports, each number once: what eval/reproduce_paper.py compares its
# Monte Carlo against (it reads this file) and what docs/paper/README.md cites.
# Source: docs/model.md, "Results the paper reports" (result 1-5) and the legend of the
# paper's Fig. 4 ("Parameters of the paper scenario"). Units are in the key names.
# Per result: `claim` (the quantity, as the table names it), `paper` (the reported value as the
# table shows it), the number(s) compared, and `source`.

heading_error:
  claim: "heading error γ, |mean over the last 50 s| (paper scenario, one run)"
  paper: "6.7 arcmin (Fig. 4 legend: gamust = 6.64478 arcmin)"
  value_arcmin: 6.7
  legend_gamust_arcmin: 6.64478
  source: "result 1 (one run; gains found by numerical trials); Fig. 4 legend"

observability:
  claim: "observable states: rank of M = [H; HA; ...; HA^8]"
  paper: "6 of 9 (Z drifts not observable)"
  rank: 6
  states: 9
  source: "result 2"

heading_1deg:
  claim: "heading error at headings 0 ± 1 deg"
  paper: "about 0.5 deg (30 arcmin)"
  value_arcmin: 30.0
  source: "result 3 (the term −V_E γ in y2 is then small)"

heading_179deg:
  claim: "heading error at headings 180 ± 1 deg"
  paper: "about 0.5 deg (30 arcmin)"
  value_arcmin: 30.0
  source: "result 3"

z_compensation:
  claim: "heading error with the systematic Z drift compensated (B[γ,3] = −1)"
  paper: "1.7 arcmin"
  value_arcmin: 1.7
  source: "result 4"

drift_2dph:
  claim: "heading error with systematic drifts raised to 2 deg/h"
  paper: "about 3 arcmin"
  value_arcmin: 3.0
  source: "result 5"

omega_x_estimate:
  claim: "estimate of the systematic X drift at the end (paper scenario)"
  paper: "0.2527811 deg/h (one run; truth 0.2)"
  value_dph: 0.2527811
  truth_dph: 0.2
  source: "Fig. 4 legend (omdx estimate; omdxc = 0.2 deg/h)"
