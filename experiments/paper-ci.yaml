# paper.yaml reduced for CI (tests/test_experiments.py): the same methods and axes, fewer cells,
# one seed, a 1.5 km network and a few minutes of traffic. Seconds, not hours; the numbers mean nothing.
name: paper-ci
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [0, 70]
densities: [300, 900]
seeds: [0]
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 240
  max_drain_s: 120
