# recovery.yaml reduced for CI (tests/test_experiments.py): the same methods, demands and 70 % -> 30 % shift
# on a 1.5 km network: 5 min before the shift and 6 min after it (two 5-minute windows), one seed.
name: recovery-ci
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [70]
densities: [900, 2400]
seeds: [0]
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 660
  max_drain_s: 120
  penetration_schedule: [[360, 30]]
