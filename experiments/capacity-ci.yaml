# capacity.yaml reduced for CI (tests/test_experiments.py): every method, the lowest and highest demand,
# one penetration, one seed, a 1.5 km network and a few minutes of traffic.
name: capacity-ci
methods: [human, rule-based, game-theory, trust-sensitive-hv, noncoop-marl, marl, marl-gt, trust-marl]
penetrations: [70]
densities: [900, 4000]
seeds: [0]
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 240
  max_drain_s: 120
