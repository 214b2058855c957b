# experiments/learned-2400.yaml under 0.4.4's IDM bound with the 0.4.4 policies (policies/idm-0.4.4/):
# the near-capacity check of issue 28, the `idm` rows beside learned-2400's `safe` ones.
#   trustmarl run experiments/learned-2400-idm.yaml --jobs 2
name: learned-2400-idm
methods: [trust-marl, marl-gt]
penetrations: [70]
densities: [2400]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]   # 10: at 3 seeds (0.5.0) and at 5 (0.6.0: -56 ± 98 veh/h) the throughput CI allowed no verdict (issue 28); fixed before seeds 5-9 ran
policies:
  trust-marl: policies/idm-0.4.4/trust-marl/policy.pt
  marl-gt: policies/idm-0.4.4/marl-gt/policy.pt
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
  learned_accel_bound: idm
