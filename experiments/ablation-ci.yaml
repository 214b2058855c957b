# ablation.yaml reduced for CI (tests/test_experiments.py): the same methods and axes, fewer cells,
# one seed, a 1.5 km network and a few minutes of traffic.
name: ablation-ci
methods: [rule-based, game-theory, marl, marl-gt, trust-marl]
penetrations: [30, 100]
densities: [900]
seeds: [0]
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 240
  max_drain_s: 120
