# The three readings of a human close follower (scenario.trust.evidence.human_close_followers, Eq 18) side by side,
# 900 veh/h, 70 % CAV, default mix, 2 seeds: which one puts aggressive drivers below τ and the others at or above it?
# docs/decisions/trust_integration.md, 'Human close followers'. A measurement, read by the trust probe:
#   .venv/bin/python bench/probes/trust_roles.py experiments/close-follower-readings-900.yaml
# No threshold here is set from its numbers: the readings have none of their own.
name: close-follower-readings-900
methods: [human, game-theory, marl-gt, trust-marl,
          human-free-road, game-theory-free-road, marl-gt-free-road, trust-marl-free-road,
          human-tailgating, game-theory-tailgating, marl-gt-tailgating, trust-marl-tailgating]
penetrations: [70]
densities: [900]
seeds: [0, 1]
aliases:
  human-free-road: {method: human, scenario: {trust: {evidence: {human_close_followers: headway-at-free-road}}}}
  game-theory-free-road: {method: game-theory, scenario: {trust: {evidence: {human_close_followers: headway-at-free-road}}}}
  marl-gt-free-road: {method: marl-gt, scenario: {trust: {evidence: {human_close_followers: headway-at-free-road}}}}
  trust-marl-free-road: {method: trust-marl, scenario: {trust: {evidence: {human_close_followers: headway-at-free-road}}}}
  human-tailgating: {method: human, scenario: {trust: {evidence: {human_close_followers: tailgating-only}}}}
  game-theory-tailgating: {method: game-theory, scenario: {trust: {evidence: {human_close_followers: tailgating-only}}}}
  marl-gt-tailgating: {method: marl-gt, scenario: {trust: {evidence: {human_close_followers: tailgating-only}}}}
  trust-marl-tailgating: {method: trust-marl, scenario: {trust: {evidence: {human_close_followers: tailgating-only}}}}
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
