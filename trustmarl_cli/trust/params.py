"""Trust-model and reward parameters (Table 2), plus the δ thresholds the paper leaves open."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TrustParams:
    """Parameters of Eqs 7-13 and 17-18; defaults are Table 2 unless marked 'ours'."""

    initial_trust: float = 0.5
    """T_ij(0), trust towards a vehicle never met before (Table 2) [-]."""
    alpha_hat: float = 0.6
    """α̂, EWMA smoothing factor of Eq 17 (Table 2) [-]."""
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
    leader_brake_threshold_mps2: float = 1.5
    """Ours: a leader braking harder than this without a reason ahead earns δ = 0 (Eq 18);
    equals the IDM comfortable deceleration b of Table 2 [m/s^2]."""
    gap_tolerance_m: float = 0.1
    """Ours: a target-lane follower may close the gap by this much per interaction step
    and still earn δ = 1 (Eq 18); absorbs position noise [m]."""

    def __post_init__(self) -> None:
        checks = {
            "initial_trust": 0.0 <= self.initial_trust <= 1.0,
            "alpha_hat": 0.0 < self.alpha_hat < 1.0,
            "tau": 0.0 <= self.tau < 1.0,
            "scan_range_m": self.scan_range_m > 0.0,
            "d_safe_m": self.d_safe_m >= 0.0,
            "v_desired_mps": self.v_desired_mps > 0.0,
            "w_safety": self.w_safety >= 0.0,
            "w_comfort": self.w_comfort >= 0.0,
            "w_efficiency": self.w_efficiency >= 0.0,
            "leader_brake_threshold_mps2": self.leader_brake_threshold_mps2 > 0.0,
            "gap_tolerance_m": self.gap_tolerance_m >= 0.0,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"TrustParams: out of range: {', '.join(bad)}")
