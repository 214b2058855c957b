# Figures 6-7 (Section 6.3): time-varying demand over 6 h, peaking at 1,000 veh/h on the mainline and
# 250 veh/h on the ramp. Outputs: the flows table's bottleneck, ramp and downstream groups over time.
# Figure 6 itself is not in our copy of the paper (its caption and the peaks are); the shape below is our
# reading of the text: a rise to the peak in the first 30 min, the peak held to 1.5 h (the paper's
# "post-1.5 h capacity drop"), a decline to half at 4 h and to nothing at 6 h ("the collapse toward zero flow").
# Linear between points, as Figure 6 draws it. The density is the profile's peak total (1,000 + 250):
# the profile is scaled by density / peak, so 1250 runs it as written (docs/decisions/scenario.md).
# No warm-up: the profile starts low on an empty road and the figures span the whole 6 h.
# The penetration is not given for Section 6.3; 70 % is the paper's mixed setting elsewhere.
# registered. Reduced variant: dynamic-ci.yaml.
name: dynamic
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [70]
densities: [1250]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 0
  duration_s: 21600
  max_drain_s: 1800
  demand_profile:
    interpolation: linear
    mainline: [[0, 300], [1800, 1000], [5400, 1000], [14400, 500], [21600, 0]]   # [time_s, veh_per_h]
    ramp:     [[0, 75],  [1800, 250],  [5400, 250],  [14400, 125], [21600, 0]]
