# Table 3 (Section 6.1): the ablation at high density (900 veh/h), over the mixed and full CAV shares, 10 seeds,
# 1 h warm-up + 5 h collection; rule-based is the reference the reductions are taken against.
# 0 % is left out: without CAVs no method controls anything, so every variant drives the same traffic.
# The paper's methods: [rule-based, game-theory, marl, marl-gt, trust-marl] (5 x 3 x 10 = 150 jobs).
# Reduced variant: ablation-ci.yaml.
name: ablation
methods: [rule-based, game-theory, marl, marl-gt, trust-marl]
penetrations: [30, 70, 100]
densities: [900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 3600
  duration_s: 18000
