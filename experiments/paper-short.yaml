# Figure 5's cells (Section 5.1) at the learned tables' horizon: paper.yaml's methods, penetrations and densities,
# 400 s warm-up + 15 min collection (as learned-900.yaml) instead of 1 h + 5 h, 10 seeds: under 1 CPU hour instead
# of 9, so that the README can quote a Figure 5 at the current version. paper.yaml stays the paper's reading.
#   trustmarl run experiments/paper-short.yaml --jobs 2
#   trustmarl report results/paper-short --paired-against rule-based
name: paper-short
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [0, 30, 70, 100]
densities: [300, 600, 900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
