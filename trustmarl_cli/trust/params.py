"""Trust-model and reward parameters (Table 2); the δ evidence thresholds are `spec.TrustEvidenceSpec`."""

from __future__ import annotations

from dataclasses import dataclass

TRUST_UPDATES = ("ewma", "asymmetric")  # the rules `trust.update.next_trust` applies; the spec's `TrustSpec.update`
TRUST_SHARINGS = ("pairwise", "fleet")  # whose observations a CAV's trust pools; the spec's `TrustSpec.sharing`


@dataclass(frozen=True)
class TrustParams:
    """Parameters of Eqs 7-13 and 17-18; defaults are Table 2 unless marked 'ours'.

    An episode's come from its scenario through `control.params.EpisodeParams.for_scenario`, the one
    place that reads them; the functions of this package take them as arguments, never as defaults.
    """

    initial_trust: float = 0.5
    """T_ij(0), trust towards a vehicle never met before (Table 2) [-]."""
    alpha_hat: float = 0.6
    """α̂, EWMA smoothing factor of Eq 17 (Table 2); read by the "ewma" update only [-]."""
    update: str = "ewma"
    """Which update takes Eq 17's place: "ewma" (Eq 17 itself, the paper's) or "asymmetric" (ours: Eq 17 with the
    rate α_up towards a cooperation and α_down towards a defection; docs/decisions/robust_trust.md) [-]."""
    alpha_up: float = 0.3
    """Ours: α_up, the asymmetric update's rate when δ lies above T (a cooperation): Table 2's α̂ halved, so that
    two cooperations in a row are needed to regain τ after a defection (docs/decisions/robust_trust.md) [-]."""
    alpha_down: float = 0.9
    """Ours: α_down, the asymmetric update's rate when δ lies below T (a defection): one defection takes any
    driver below τ (docs/decisions/robust_trust.md) [-]."""
    sharing: str = "pairwise"
    """Whose judgements a CAV's trust pools: "pairwise", its own (T_ij, Eq 17 per pair, the paper's reading) or
    "fleet" (ours: every CAV's, shared over V2V, one T_j per trusted vehicle; docs/decisions/trust_sharing.md) [-]."""
    tau: float = 0.4
    """τ, trust threshold of Eqs 13 and 19 (Table 2) [-]."""
    scan_range_m: float = 100.0
    """d_s, radius inside which neighbours are observed and trusted (Table 2) [m]."""
    d_safe_m: float = 4.0
    """d_safe, headway below which Eq 9 charges a safety penalty (Table 2) [m]."""
    v_desired_mps: float = 30.0
    """v_desired, free-flow desired speed of Eq 11 (Table 2) [m/s]."""
    w_safety: float = 1.0
    """w_s, weight of the safety term in Eq 8 (Table 2) [-]."""
    w_comfort: float = 1.0
    """w_c, weight of the comfort term in Eq 8 (Table 2) [-]."""
    w_efficiency: float = 1.0
    """w_e, weight of the efficiency term in Eq 8 (Table 2) [-]."""
    uniform_cooperation_factor: float = 0.18
    """Ours: λ of Eq 7 for the learned methods without trust (`marl`, `marl-gt`), whose Eq 12 weights are
    uniform: the mean λ (Eq 13) that `trust-marl` has over its training decisions, so that Table 3's rows
    differ only in where trust comes from (bench/probes/cooperation_factor.py; docs/decisions/learning.md) [-]."""

    def __post_init__(self) -> None:
        checks = {
            "initial_trust": 0.0 <= self.initial_trust <= 1.0,
            "alpha_hat": 0.0 < self.alpha_hat < 1.0,
            "update": self.update in TRUST_UPDATES,
            "sharing": self.sharing in TRUST_SHARINGS,
            "alpha_up": 0.0 < self.alpha_up < 1.0,
            "alpha_down": 0.0 < self.alpha_down < 1.0,
            "tau": 0.0 <= self.tau < 1.0,
            "scan_range_m": self.scan_range_m > 0.0,
            "d_safe_m": self.d_safe_m >= 0.0,
            "v_desired_mps": self.v_desired_mps > 0.0,
            "w_safety": self.w_safety >= 0.0,
            "w_comfort": self.w_comfort >= 0.0,
            "w_efficiency": self.w_efficiency >= 0.0,
            "uniform_cooperation_factor": 0.0 <= self.uniform_cooperation_factor <= 1.0,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"TrustParams: out of range: {', '.join(bad)}")
