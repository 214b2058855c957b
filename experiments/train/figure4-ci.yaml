# figure4.yaml reduced for CI (tests/test_train_matrix.py): the same five lines, one seed, stage 1 only,
# a 1.5 km corridor and a few dozen decisions per training. Seconds, not hours; the curves mean nothing.
name: figure4-ci
lines:
  - {method: trust-marl, algorithm: masac}
  - {method: marl, algorithm: masac}
  - {method: marl, algorithm: maddpg}
  - {method: marl, algorithm: mappo}
  - {method: marl, algorithm: maa2c}
seeds: [0]
stage: "1"
steps: 40
episode: {mainline_length_m: 1500, merge_position_m: 600, warmup_s: 20, duration_s: 40, decision_interval_s: 0.5}
learner: {warmup_steps: 20, batch_size: 16, updates_per_step: 0.5, rollout_steps: 20, a2c_rollout_steps: 8, replay_capacity: 5000}
