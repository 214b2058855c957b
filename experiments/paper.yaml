# The paper's full matrix for the methods implemented so far (Section 5.1):
# 0/30/70/100 % CAVs x 300/600/900 veh/h x 10 seeds, 1 h warm-up, 5 h collection.
name: paper
methods: [human, rule-based, game-theory, trust-sensitive-hv]
penetrations: [0, 30, 70, 100]
densities: [300, 600, 900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 3600
  duration_s: 18000
