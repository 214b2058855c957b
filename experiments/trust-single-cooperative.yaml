# Issue 7 acceptance, trust in a single-style population (cooperative humans only): 800 veh/h, 50 % CAV, 5 seeds.
densities:
- 800
methods:
- human
name: trust-single-cooperative
penetrations:
- 50
scenario:
  drivers:
    styles:
      aggressive:
        closes_gaps: true
        desired_speed_mps:
        - 31.5
        - 1.5
        max_accel_mps2:
        - 1.4
        - 0.15
        politeness:
        - 0.0
        - 0.02
        share: 0.0
        time_headway_s:
        - 0.9
        - 0.1
        yield_from_m: null
      cooperative:
        closes_gaps: false
        desired_speed_mps:
        - 28.5
        - 1.5
        max_accel_mps2:
        - 0.9
        - 0.1
        politeness:
        - 0.5
        - 0.1
        share: 1.0
        time_headway_s:
        - 1.5
        - 0.1
        yield_from_m: 10.0
      normal:
        closes_gaps: false
        desired_speed_mps:
        - 30.0
        - 1.5
        max_accel_mps2:
        - 1.0
        - 0.1
        politeness:
        - 0.2
        - 0.05
        share: 0.0
        time_headway_s:
        - 1.2
        - 0.1
        yield_from_m: -10.0
  duration_s: 900
  max_drain_s: 600
  warmup_s: 400
seeds:
- 0
- 1
- 2
- 3
- 4
