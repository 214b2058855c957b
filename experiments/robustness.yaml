# Where trust matters (issue 29, item 5): the game and learned methods on five traffic variants at 50 % CAV and
# 1,200 veh/h, paper geometry, 400 s + 15 min, 5 seeds. Every variant pairs trust-marl with marl-gt and
# trust-sensitive-hv with game-theory on the same seeds; two more trust-marl rows (method aliases,
# docs/decisions/adversarial_trust.md) run the plain policy under the asymmetric trust update
# (docs/decisions/robust_trust.md) and the policy trained against deception (experiments/train/deception.yaml);
# two more run trust-sensitive-hv and the plain trust-marl policy with every CAV's judgements pooled
# over V2V (`trust.sharing: fleet`, docs/decisions/trust_sharing.md).
#   trustmarl train experiments/train/deception.yaml --jobs 1     # first: policies/trust-marl-deception/
#   trustmarl run experiments/robustness.yaml --jobs 2
#   trustmarl report results/robustness --paired-against marl-gt
# No parameter here is set from these runs' metrics: the mixes and the geometry are the issue's, the noise's
# size is docs/decisions/stochastic_humans.md's.
name: robustness
methods: [human, game-theory, trust-sensitive-hv, marl-gt, trust-marl, trust-marl-robust, trust-marl-deception,
          trust-sensitive-hv-fleet, trust-marl-fleet]
penetrations: [50]
densities: [1200]
seeds: [0, 1, 2, 3, 4]
aliases:
  trust-marl-robust:                 # the shipped trust-marl policy, trust updated by the asymmetric rule
    method: trust-marl
    scenario: {trust: {update: asymmetric}}
  trust-marl-deception:              # trust-marl trained against deception (its checkpoint below)
    method: trust-marl
  trust-sensitive-hv-fleet:          # trust-sensitive-hv, each CAV's judgements pooled over V2V (one T_j per vehicle)
    method: trust-sensitive-hv
    scenario: {trust: {sharing: fleet}}
  trust-marl-fleet:                  # the shipped trust-marl policy under fleet-shared trust (not retrained for it)
    method: trust-marl
    scenario: {trust: {sharing: fleet}}
policies:
  trust-marl-deception: policies/trust-marl-deception/trust-marl/policy.pt
scenario:
  warmup_s: 400
  duration_s: 900
  max_drain_s: 600
variants:
  - name: default-mix                # Table 2's mix: 30 % cooperative, 50 % normal, 20 % aggressive
  - name: aggressive-heavy           # aggressive 0.6
    drivers:
      styles:
        cooperative: {share: 0.1}
        normal: {share: 0.3}
        aggressive: {share: 0.6}
  - name: deceptive-0.3              # 30 % deceptive: cooperative until the acceleration lane, then aggressive
    drivers:
      styles:
        cooperative: {share: 0.2}
        normal: {share: 0.3}
        aggressive: {share: 0.2}
        deceptive:                   # honest phase: the cooperative traits; the switch and after: the defaults
          share: 0.3
          desired_speed_mps: [28.5, 1.5]
          time_headway_s: [1.5, 0.1]
          max_accel_mps2: [0.9, 0.1]
          politeness: [0.5, 0.1]
          yield_from_m: 10.0
          closes_gaps: false
  - name: accel-lane-150             # a 150 m acceleration lane instead of 250 m
    geometry: {accel_lane_length_m: 150}
  - name: stochastic-humans          # acceleration noise on the human drivers (traffic/noise.py)
    drivers: {accel_noise_mps2: 0.2}
