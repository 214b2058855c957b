"""Lane-change game parameters (Section 4.3, Table 1, Table 2).

Only the γ weights are the paper's (Table 2). The α, β of Eq 22, the CAV design
probabilities, the style anchors and the kinematic constants are ours,
argued in docs/decisions/trust_game.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Probabilities = tuple[float, float, float, float]  # over follower strategies (accelerate, keep, decelerate, change lane)


@dataclass(frozen=True)
class GameParams:
    """Weights, payoff coefficients and kinematics of the cooperative (Eq 20) and non-cooperative (Eq 22) games."""

    # --- Eq 20 weights (Table 2) ---
    gamma_eff: float = 0.3
    """γ_eff, weight of the efficiency payoff R_eff (Table 2) [-]."""
    gamma_comf: float = 0.3
    """γ_comf, weight of the comfort payoff R_comf (Table 2) [-]."""
    gamma_lc: float = 0.2
    """γ_lc, weight of the discretionary lane-change payoff R_lc (Table 2) [-]."""
    gamma_mlc: float = 0.2
    """γ_mlc, weight of the mandatory lane-change payoff R_mlc (Table 2) [-]."""

    # --- kinematics every strategy implies (ours; IDM/MOBIL values from Table 2) ---
    horizon_s: float = 2.0
    """Prediction horizon over which each strategy's acceleration is held [s]."""
    accel_mps2: float = 1.0
    """Acceleration of the 'accelerate' strategy and the ego's cap (IDM a, Table 2) [m/s^2]."""
    decel_mps2: float = 1.0
    """Deceleration of the 'decelerate' strategy and the ego's planned cap: the strongest braking a CAV
    commands (control.params.CAV_MAX_DECEL), so plan and execution agree [m/s^2]."""
    emergency_decel_mps2: float = 4.0
    """Braking forced on a player when the merge turns out unsafe (MOBIL b_safe, Table 2) [m/s^2]."""
    min_gap_m: float = 2.0
    """Standstill gap a merge must keep (IDM s0, Table 2) [m]."""
    accepted_time_gap_s: float = 1.0
    """Time gap a merge must keep on top of min_gap_m, front and rear: the scenario's pet_conflict_s [s]."""
    min_ttc_s: float = 1.5
    """Time to collision a merge must keep, front and rear: the scenario's ttc_conflict_s [s]."""
    v_desired_mps: float = 30.0
    """Desired speed both players aim for (Table 2) [m/s]."""
    scan_range_m: float = 100.0
    """d_s: a lane's leader closer than this caps the speed of that lane (scan range, Table 2) [m]. In an
    episode it is the trust model's d_s, set by `control.params.EpisodeParams.for_scenario`."""
    lane_change_cost: float = 0.1
    """R_lc charged for each discretionary lane change, by ego or follower [-]."""
    urgency_range_m: float = 250.0
    """Distance to the lane end over which mandatory urgency grows from 0.5 to 1 (acceleration-lane length) [m]."""

    # --- Eq 22 coefficients (ours; ε = δ = 0) ---
    alpha0: tuple[float, float] = (0.0, 0.0)
    """α^0 of the ego's payoff P per ego strategy (change, keep) [-]."""
    alpha1_s2pm: float = 0.5
    """α^1, weight of the ego's realized acceleration in P [s^2/m]."""
    alpha2_spm: float = 1.0
    """α^2, weight of the ego's speed change towards v_desired in P [s/m]."""
    beta0: Probabilities = (0.0, 0.0, 0.0, -0.5)
    """β^0 of the follower's payoff Q per follower strategy; changing lane costs effort [-]."""
    beta1_s2pm: float = 0.5
    """β^1, weight of the follower's realized acceleration in Q [s^2/m]."""
    beta2_spm: float = 1.0
    """β^2, weight of the follower's speed change towards v_desired in Q [s/m]."""
    noncoop_payoff: Literal["as_printed", "expected"] = "as_printed"
    """Eq 23 as printed, Σ_n (P_n1 + p_n Q_n1), or the textbook expectation Σ_n p_n P_n1."""

    # --- Harsanyi type probabilities (ours) ---
    cav_p: Probabilities = (0.1, 0.3, 0.5, 0.1)
    """p_n of a CAV follower when the ego changes: a design parameter leaning to yielding [-]."""
    cav_q: Probabilities = (0.2, 0.6, 0.1, 0.1)
    """q_n of a CAV follower when the ego keeps its lane [-]."""
    aggressive_p: Probabilities = (0.55, 0.30, 0.10, 0.05)
    """p_n of a human follower inferred at trust 0: closes the gap [-]."""
    aggressive_q: Probabilities = (0.35, 0.50, 0.10, 0.05)
    """q_n of a human follower inferred at trust 0 [-]."""
    yielding_p: Probabilities = (0.05, 0.25, 0.60, 0.10)
    """p_n of a human follower inferred at trust 1: opens the gap [-]."""
    yielding_q: Probabilities = (0.10, 0.70, 0.10, 0.10)
    """q_n of a human follower inferred at trust 1 [-]."""

    def __post_init__(self) -> None:
        problems = []
        for name in ("gamma_eff", "gamma_comf", "gamma_lc", "gamma_mlc", "lane_change_cost"):
            if getattr(self, name) < 0.0:
                problems.append(f"{name}: must be >= 0")
        for name in ("horizon_s", "accel_mps2", "decel_mps2", "emergency_decel_mps2", "v_desired_mps",
                     "scan_range_m", "urgency_range_m", "min_ttc_s"):
            if getattr(self, name) <= 0.0:
                problems.append(f"{name}: must be > 0")
        for name in ("cav_p", "cav_q", "aggressive_p", "aggressive_q", "yielding_p", "yielding_q"):
            probs = getattr(self, name)
            if len(probs) != 4 or min(probs) <= 0.0 or abs(sum(probs) - 1.0) > 1e-9:
                problems.append(f"{name}: needs 4 probabilities > 0 summing to 1 (Section 4.3.3)")
        if self.noncoop_payoff not in ("as_printed", "expected"):
            problems.append("noncoop_payoff: must be 'as_printed' or 'expected'")
        if problems:
            raise ValueError("GameParams: " + "; ".join(problems))
