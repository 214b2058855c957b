# Issue 16's near-capacity check: trust-marl against human at 2,400 veh/h and 70 % CAV, paper geometry,
# 400 s warm-up + 15 min collection, shipped policy, 5 seeds (collisions and teleports per episode);
# game-theory and marl-gt beside it, the two methods whose games trust-marl's share (learning.md).
#   trustmarl run experiments/learned-2400.yaml --jobs 2
name: learned-2400
methods: [human, game-theory, trust-marl, marl-gt]
penetrations: [70]
densities: [2400]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]   # 10: at 3 seeds (0.5.0) and at 5 (0.6.0: -56 ± 98 veh/h) the throughput CI allowed no verdict (issue 28); fixed before seeds 5-9 ran
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
