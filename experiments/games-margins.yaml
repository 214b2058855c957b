# Issue 7 acceptance, games keep the conflict margins: 900 veh/h, 100 % CAV, 10 seeds, game methods vs rule-based.
name: games-margins
methods: [rule-based, game-theory, trust-sensitive-hv]
penetrations: [100]
densities: [900]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 400
  duration_s: 600
  max_drain_s: 600
