# robustness.yaml reduced for CI (tests/test_experiments.py): the same methods, aliases and variants, one seed,
# a 1.5 km network and two minutes of traffic. Seconds, not hours; the numbers mean nothing. The deception alias
# runs the shipped trust-marl policy (policies/trust-marl/policy.pt, its method's default) until
# policies/trust-marl-deception/ is shipped: CI tests the plumbing, not that policy.
name: robustness-ci
methods: [human, game-theory, trust-sensitive-hv, marl-gt, trust-marl, trust-marl-robust, trust-marl-deception,
          trust-sensitive-hv-fleet, trust-marl-fleet]
penetrations: [50]
densities: [1200]
seeds: [0]
aliases:
  trust-marl-robust: {method: trust-marl, scenario: {trust: {update: asymmetric}}}
  trust-marl-deception: {method: trust-marl}
  trust-sensitive-hv-fleet: {method: trust-sensitive-hv, scenario: {trust: {sharing: fleet}}}
  trust-marl-fleet: {method: trust-marl, scenario: {trust: {sharing: fleet}}}
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 120
  max_drain_s: 60
variants:
  - name: default-mix
  - name: aggressive-heavy
    drivers: {styles: {cooperative: {share: 0.1}, normal: {share: 0.3}, aggressive: {share: 0.6}}}
  - name: deceptive-0.3
    drivers:
      styles:
        cooperative: {share: 0.2}
        normal: {share: 0.3}
        aggressive: {share: 0.2}
        deceptive: {share: 0.3, desired_speed_mps: [28.5, 1.5], time_headway_s: [1.5, 0.1],
                    max_accel_mps2: [0.9, 0.1], politeness: [0.5, 0.1], yield_from_m: 10.0, closes_gaps: false}
  - name: accel-lane-150
    geometry: {accel_lane_length_m: 150}
  - name: stochastic-humans
    drivers: {accel_noise_mps2: 0.2}
