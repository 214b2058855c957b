# The embedded default: the baselines and trust-marl (its shipped policy, policies/trust-marl/policy.pt),
# a few minutes on 2 cores.
# Paper geometry (10 km mainline, 250 m acceleration lane), short warm-up and collection.
name: quick
methods: [human, rule-based, game-theory, trust-sensitive-hv, trust-marl]
penetrations: [0, 30, 70, 100]   # percent of CAVs
densities: [300, 600, 900]       # veh/h, all origins together (80 % mainline, 20 % ramp)
seeds: [0, 1]
scenario:
  warmup_s: 400                  # about one mainline travel time, so the road is filled
  duration_s: 600
  max_drain_s: 600
