# Issue 8 target: the learned methods against human and rule-based at 70 % CAVs and 900 veh/h
# (paper geometry, short episodes: 400 s warm-up + 600 s collection), shipped policies, 10 seeds.
name: learned-eval
methods: [human, rule-based, trust-marl, marl, marl-gt, noncoop-marl]
penetrations: [70]
densities: [900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 400
  duration_s: 600
  max_drain_s: 600
