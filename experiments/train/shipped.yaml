# The four shipped policies (policies/<method>/policy.pt, which `trustmarl run` loads by default):
# MASAC over the whole curriculum, seed 0. `trustmarl train experiments/train/shipped.yaml --jobs 2`
# trains them into training/shipped/ and copies each finished policy, its progress and its curves to
# policies/<method>/ (publish_to). Resumable: rerun to continue.
name: shipped
methods: [trust-marl, marl-gt, marl, noncoop-marl]
algorithms: [masac]
seeds: [0]
stage: curriculum
steps: 12000                # decision steps per stage (5 stages): 1,000 simulated minutes at 1 s decisions, 10x 0.3.x
publish_to: policies
