# Issue 7's single-style populations (human, 800 veh/h, 50 % CAV, 5 seeds: experiments/trust-single-*.yaml) under the
# three readings of a human close follower (docs/decisions/trust_integration.md, 'Human close followers'):
#   .venv/bin/python bench/probes/trust_roles.py experiments/close-follower-readings-single.yaml
# Each variant holds one style only, so the probe's groups are the variants.
name: close-follower-readings-single
methods: [human, human-free-road, human-tailgating]
penetrations: [50]
densities: [800]
seeds: [0, 1, 2, 3, 4]
aliases:
  human-free-road: {method: human, scenario: {trust: {evidence: {human_close_followers: headway-at-free-road}}}}
  human-tailgating: {method: human, scenario: {trust: {evidence: {human_close_followers: tailgating-only}}}}
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
variants:
  - {name: cooperative-only, drivers: {styles: {cooperative: {share: 1.0}, normal: {share: 0.0}, aggressive: {share: 0.0}}}}
  - {name: normal-only, drivers: {styles: {cooperative: {share: 0.0}, normal: {share: 1.0}, aggressive: {share: 0.0}}}}
  - {name: aggressive-only, drivers: {styles: {cooperative: {share: 0.0}, normal: {share: 0.0}, aggressive: {share: 1.0}}}}
