# Table 4 (Section 6.2.5): recovery time after the CAV share drops from 70 % to 30 %.
# 1 h warm-up, then 30 min at 70 % (the pre-shift reference), the shift at 5,400 s, and 60 min after it
# (the paper's longest reading is "> 1,000 s"); 10 seeds.
# Three demands (measured: docs/decisions/scenario.md, "Recovery at near capacity"): the paper's 900 veh/h,
# where traffic flows freely and a 5-minute window's Poisson noise (about +-11 %) is the only "drop";
# 2,400 veh/h, near the capacity of the merge under trust-sensitive-hv with 70 % CAVs (and under rule-based
# before its missed-slot fix; it now carries what human drivers carry); and
# 3,000 veh/h, just past its capacity with human drivers (about 2,750 veh/h), where a method whose CAVs
# carry more than humans would lose throughput when the CAV share drops.
# registered. Reduced variant: recovery-ci.yaml.
name: recovery
methods: [rule-based, noncoop-marl, trust-sensitive-hv, trust-marl]
penetrations: [70]
densities: [900, 2400, 3000]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
scenario:
  warmup_s: 3600
  duration_s: 5400
  max_drain_s: 1800
  penetration_schedule: [[5400, 30]]   # [time_s, penetration_pct]
