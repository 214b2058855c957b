# Figure 4: the five training curves (trust-marl = MASAC with trust; MASAC, MADDPG, MAPPO and MAA2C
# without trust, i.e. the `marl` method) x 10 seeds over the whole curriculum (Section 5.2), the same
# budget for every line. `trustmarl train experiments/train/figure4.yaml --jobs 2`, then
# `trustmarl report training/figure4` draws the curves with 90 % bands. Resumable: rerun to continue.
name: figure4
lines:
  - {method: trust-marl, algorithm: masac}
  - {method: marl, algorithm: masac}
  - {method: marl, algorithm: maddpg}
  - {method: marl, algorithm: mappo}
  - {method: marl, algorithm: maa2c}
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
stage: curriculum
steps: 2000                 # decision steps per stage (5 stages; 1 s decisions): 10,000 simulated seconds
                            # per run, about 6 CPU hours for the 50 runs on this 2-core machine (issue 16)
# Every finished run's curves, one file, shipped in git (0.6.0: CAV followers judged by their own bound).
# Earlier figures stay: policies/figure4_training-0.5.0.parquet (the safe bound, seeds 0-6),
# figure4_training-0.4.4.parquet (the IDM bound) and figure4_training.parquet (0.4.3, seeds 0-6). Job ids carry
# the code version, so a run at a later version writes its own file (a curves_to holding other jobs' curves
# stops the run rather than drop them).
curves_to: policies/figure4_training-0.6.0.parquet
