# Figure 5 (Section 5.1): collision rate, travel time and jerk over
# 0/30/70/100 % CAVs x 300/600/900 veh/h (80 % mainline, 20 % ramp) x 10 seeds,
# 1 h warm-up + 5 h collection.
# The paper's methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl] (4 x 4 x 3 x 10 = 480 jobs).
name: paper
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [0, 30, 70, 100]
densities: [300, 600, 900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 3600
  duration_s: 18000
