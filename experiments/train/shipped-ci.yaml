# shipped.yaml reduced for CI (tests/test_train_matrix.py): the four methods, stage 1 only, a 1.5 km
# corridor and a few dozen decisions; published to training/shipped-ci-policies/ (relative to the
# working directory), never over the shipped policies.
name: shipped-ci
methods: [trust-marl, marl-gt, marl, noncoop-marl]
algorithms: [masac]
seeds: [0]
stage: "1"
steps: 40
episode: {mainline_length_m: 1500, merge_position_m: 600, warmup_s: 20, duration_s: 40, decision_interval_s: 0.5}
learner: {warmup_steps: 20, batch_size: 16, updates_per_step: 0.5, replay_capacity: 5000}
publish_to: training/shipped-ci-policies
