# dynamic.yaml reduced for CI (tests/test_experiments.py): the same methods and profile shape, compressed
# from 6 h to 10 min, on a 1.5 km network.
name: dynamic-ci
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [70]
densities: [1250]
seeds: [0]
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 0
  duration_s: 600
  max_drain_s: 120
  demand_profile:
    interpolation: linear
    mainline: [[0, 300], [50, 1000], [150, 1000], [400, 500], [600, 0]]
    ramp:     [[0, 75],  [50, 250],  [150, 250],  [400, 125], [600, 0]]
