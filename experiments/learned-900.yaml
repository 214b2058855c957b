# Issue 16's evaluation: the learned methods against the baselines at 900 veh/h, 70 % and 100 % CAV,
# paper geometry, 400 s warm-up + 15 min collection, shipped policies, 10 seeds. Table 3's rows
# (trust-marl, marl-gt, marl, game-theory against rule-based), trust-marl against human, and noncoop-marl
# (ref [58]) beside them.
#   trustmarl run experiments/learned-900.yaml --jobs 2
#   trustmarl report results/learned-900 --paired-against rule-based
name: learned-900
methods: [human, rule-based, game-theory, trust-marl, marl, marl-gt, noncoop-marl]
penetrations: [70, 100]
densities: [900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
