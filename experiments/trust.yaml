# Trust and games next to the baselines (issue 3): all four non-learning methods,
# 30/70/100 % CAVs at 900 veh/h, 2 seeds, short paper-geometry episodes.
# The report's trust plot shows trust towards cooperative, normal and aggressive drivers.
name: trust
methods: [human, rule-based, game-theory, trust-sensitive-hv]
penetrations: [30, 70, 100]      # percent of CAVs
densities: [900]                 # veh/h
seeds: [0, 1]
scenario:
  warmup_s: 400                  # about one mainline travel time, so the road is filled
  duration_s: 1800
  max_drain_s: 600
