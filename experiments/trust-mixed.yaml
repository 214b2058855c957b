# Issue 7 acceptance, trust in mixed traffic: 750 veh/h, 55 % CAV, 15 min, 3 seeds (no test uses it).
name: trust-mixed
methods: [human, trust-sensitive-hv]
penetrations: [55]
densities: [750]
seeds: [0, 1, 2]
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
