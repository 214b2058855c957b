# experiments/learned-900.yaml under 0.4.4's IDM bound (scenario.learned_accel_bound: idm) with the 0.4.4
# policies (policies/idm-0.4.4/, trained under that bound; their configs clip): the comparison issue 28 asks
# for, every learned row under the `safe` bound beside the same row under `idm`. Non-learned methods are
# unaffected by the bound and run in learned-900.yaml.
#   trustmarl run experiments/learned-900-idm.yaml --jobs 2
#   trustmarl report results/learned-900-idm --paired-against rule-based
name: learned-900-idm
methods: [rule-based, trust-marl, marl, marl-gt, noncoop-marl]
penetrations: [70, 100]
densities: [900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
policies:
  trust-marl: policies/idm-0.4.4/trust-marl/policy.pt
  marl: policies/idm-0.4.4/marl/policy.pt
  marl-gt: policies/idm-0.4.4/marl-gt/policy.pt
  noncoop-marl: policies/idm-0.4.4/noncoop-marl/policy.pt
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
  learned_accel_bound: idm
