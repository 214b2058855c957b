# Beyond the paper: every method from the paper's highest demand (900 veh/h) up to and past the merge's
# capacity, at 30/70/100 % CAVs, 5 seeds, 30 min warm-up + 1 h collection (80 % mainline, 20 % ramp).
# The paper's cells flow freely (mean travel time about 300-320 s over 10 km); here throughput, delay
# and conflicts can differ between methods. Measured on the paper geometry (seed 0, 10 + 20 min):
# with `human` the merge carries about 2,750 veh/h at 2,800 veh/h demand and breaks down at 3,000
# (bottleneck 2,570 veh/h, 216 s ramp delay); with `rule-based` at 70 % CAVs it carries only about
# 1,900 veh/h and the ramp starves from 2,400 veh/h on (docs/decisions/scenario.md).
# registered. Reduced variant: capacity-ci.yaml.
name: capacity
methods: [human, rule-based, game-theory, trust-sensitive-hv, noncoop-marl, marl, marl-gt, trust-marl]
penetrations: [30, 70, 100]
densities: [900, 1500, 2000, 2400, 2800, 3200, 3600, 4000]
seeds: [0, 1, 2, 3, 4]
scenario:
  warmup_s: 1800
  duration_s: 3600
  max_drain_s: 1800
