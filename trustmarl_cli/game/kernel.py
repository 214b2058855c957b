"""`solve.solve_lane_change_games` (Eqs 19-23 with the outcomes of Table 1), fused into one pass.

Same equations, same results bit for bit (tests/test_games_kernel.py), far fewer
numpy calls (docs/decisions/speed.md, 'The batched games'):

- the target and the current lane's speed (`situation.lane_speed`) and the ego's change and keep
  plans (`planned_ego_accel`) as the two rows of one (2, N) array;
- the four conflict margins (`front_is_safe`, `rear_is_safe`: time gap and TTC, front and rear) in
  one `min_quadratic_on_horizon` call: the target-lane leader ahead of the ego is a fifth column
  beside the four Table 1 rows of the follower behind it, with the ego as the one behind and the
  leader, holding its speed, as the one ahead;
- the ego's and the follower's accelerations, end speeds and Eq 22 payoffs as the two halves of
  one (2, N, 4, 2) array, and |v' - v_d|, which Eq 20 (R_eff) and Eq 22 (ΔV) share, once;
- both games' answers by one look-up each: Eq 21's tie order as a fixed permutation of the 8 cells,
  the Stackelberg follower's best response (Eq 23) by one fancy index.

Every element is the same float operations on the same operands as in the reference (module
`situation`, `cooperative`, `noncooperative`, `solve`), which stays the tested one; only the arrays
are larger and fewer.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.game.cooperative import EGO_PREFERENCE, FOLLOWER_PREFERENCE, mandatory_urgency
from trustmarl_cli.game.params import GameParams
from trustmarl_cli.game.situation import (
    ACCELERATE,
    CHANGE_LANE,
    DECELERATE,
    EGO_CHANGE,
    EGO_KEEP,
    N_EGO,
    N_FOLLOWER,
    LaneChangeSituation,
    Outcomes,
    min_quadratic_on_horizon,
)
from trustmarl_cli.game.solve import GameDecision, game_is_cooperative
from trustmarl_cli.traffic import idm

# Eq 21's tie order (`cooperative.solve_cooperative`): cell k of the flat (N, 8) payoff, ego-major, is
# Table 1 cell (FOLLOWER_PREFERENCE[k % 4], EGO_PREFERENCE[k // 4]), at flat index row * 2 + column.
_COOPERATIVE_ORDER = (FOLLOWER_PREFERENCE[None, :] * N_EGO + EGO_PREFERENCE[:, None]).ravel()
_EGO_OF_CELL = np.repeat(EGO_PREFERENCE, N_FOLLOWER)
_FOLLOWER_OF_CELL = np.tile(FOLLOWER_PREFERENCE, N_EGO)
_FRONT = np.arange(N_FOLLOWER + 1) == N_FOLLOWER  # the margin column of the target-lane leader


def solve_lane_change_games_fused(sit: LaneChangeSituation, trust_ij, partner_is_cav, trust_ji=None, *,
                                  params: GameParams, tau: float, type_trust=None) -> GameDecision:
    """`solve.solve_lane_change_games` in one pass: Eqs 19-23 for N pairs, the same GameDecision bit for bit.

    `tau` is τ of Eq 19 (Table 2); `trust_ji` None: not known. `type_trust` is the trust the human
    followers' Harsanyi (p, q) are inferred from (Section 4.3.3), T_ij by default; the 'Game Theory'
    ablation (`solve.solve_without_trust`) passes T(0) and T_ij = 1.
    """
    n = sit.n_pairs
    h, v_d, b_safe = params.horizon_s, params.v_desired_mps, params.emergency_decel_mps2  # [s], [m/s], [m/s^2]
    v_e, v_f = sit.ego_speed_mps, sit.follower_speed_mps  # [m/s]

    # `lane_speed` of the target (row 0) and the current lane (row 1) [m/s].
    front_gap = np.concatenate([sit.target_front_gap_m, sit.current_front_gap_m]).reshape(2, n)
    leader_v = np.concatenate([sit.target_leader_speed_mps, sit.current_leader_speed_mps]).reshape(2, n)
    lane_v = np.where(front_gap < params.scan_range_m, np.minimum(leader_v, v_d), v_d)

    # `planned_ego_accel`: towards each lane's speed within H, the lane end a standing obstacle [m/s^2].
    toward = np.clip((lane_v - v_e) / h, -params.decel_mps2, params.accel_mps2)
    lane_end = idm.idm_acceleration(v_e, sit.distance_to_lane_end_m, 0.0, desired_speed=v_d,
                                    max_accel=params.accel_mps2, min_gap=params.min_gap_m)
    keep = np.where(sit.mandatory, np.minimum(toward[1], np.maximum(lane_end, -b_safe)), toward[1])
    floor = -v_e / h  # `_hold_speed_nonnegative` [m/s^2]
    a_change, a_keep = np.maximum(toward[0], floor), np.maximum(keep, floor)

    # `planned_follower_accel`: +a, 0, -b (not below a stop within H), 0 per Table 1 row [m/s^2].
    a_plan = np.zeros((n, N_FOLLOWER))
    a_plan[:, ACCELERATE] = 0.0 + params.accel_mps2  # as the reference's zero + a
    a_plan[:, DECELERATE] = np.maximum(-params.decel_mps2, -v_f / h)

    # `rear_is_safe` (columns 0-3: the follower behind the ego in each row) and `front_is_safe` (column 4:
    # the ego behind the target-lane leader), both margins of each in one call. Per column: g the gap [m],
    # v and a of the one behind and the one ahead [m/s, m/s^2]. The leader's acceleration is +0.0 in the
    # TTC term (a - 0.0 = a) and -0.0 in the quadratic one, where 0.5 (-0.0 - a) is the reference's
    # -0.5 a bit for bit (negation and halving are exact).
    no_follower, no_leader = np.isinf(sit.rear_gap_m), np.isinf(sit.target_front_gap_m)
    gaps = np.concatenate([np.where(no_follower, 1.0e9, sit.rear_gap_m),
                           np.where(no_leader, 1.0e9, sit.target_front_gap_m)]).reshape(2, n)
    v_l = np.where(no_leader, v_e, sit.target_leader_speed_mps)
    col_e, col_f, col_l, col_change = v_e[:, None], v_f[:, None], v_l[:, None], a_change[:, None]
    g = np.where(_FRONT, gaps[1][:, None], gaps[0][:, None])  # (N, 5)
    v_behind, v_ahead = np.where(_FRONT, col_e, col_f), np.where(_FRONT, col_l, col_e)
    a_behind = np.concatenate([a_plan, col_change], axis=1)
    a_ahead = np.where(_FRONT, 0.0, col_change)
    a_ahead_signed = np.where(_FRONT, -0.0, col_change)
    t_gap, ttc = params.accepted_time_gap_s, params.min_ttc_s  # [s]
    room, closing = g - params.min_gap_m, v_ahead - v_behind
    c0 = np.concatenate([room - t_gap * v_behind, room - ttc * (v_behind - v_ahead)]).reshape(2, n, N_FOLLOWER + 1)
    c1 = np.concatenate([closing - t_gap * a_behind, closing - ttc * (a_behind - a_ahead)]).reshape(c0.shape)
    margin_ok = min_quadratic_on_horizon(c0, c1, 0.5 * (a_ahead_signed - a_behind), h) >= 0.0
    holds = margin_ok[0] & margin_ok[1]
    front_safe = no_leader | holds[:, N_FOLLOWER]
    rear_safe = no_follower[:, None] | holds[:, :N_FOLLOWER]

    # `predict_outcomes`: realized accelerations (row 0 ego, row 1 follower) [m/s^2] and end speeds [m/s].
    leaves = np.zeros((n, N_FOLLOWER), dtype=bool)
    leaves[:, CHANGE_LANE] = sit.follower_can_change
    rear_ok = leaves | rear_safe
    conflict_change = ~front_safe[:, None] | ~rear_ok
    accel = np.empty((2, n, N_FOLLOWER, N_EGO))
    accel[0, :, :, EGO_CHANGE] = np.where(conflict_change, -b_safe, col_change)
    accel[0, :, :, EGO_KEEP] = a_keep[:, None]
    accel[1, :, :, EGO_CHANGE] = np.where(~rear_ok, -b_safe, a_plan)
    accel[1, :, :, EGO_KEEP] = a_plan
    speed = np.concatenate([v_e, v_f]).reshape(2, n, 1, 1)
    speed_end = np.maximum(speed + accel * h, 0.0)
    off_desired = np.abs(speed_end - v_d)  # |v' - v_d| of Eq 20 and of Eq 22's ΔV [m/s]
    conflict = np.zeros((n, N_FOLLOWER, N_EGO), dtype=bool)
    conflict[:, :, EGO_CHANGE] = conflict_change
    out = Outcomes(
        ego_accel_mps2=accel[0], follower_accel_mps2=accel[1], ego_speed_end_mps=speed_end[0],
        follower_speed_end_mps=speed_end[1], conflict=conflict,
        follower_leaves=np.repeat(leaves[:, :, None], N_EGO, axis=2),
        target_lane_speed_mps=lane_v[0], current_lane_speed_mps=lane_v[1],
        planned_change_mps2=a_change, planned_keep_mps2=a_keep,
    )

    # Eq 20 (`cooperative_payoffs`): R_eff, R_comf, R_lc, R_mlc; -inf where unsafe or infeasible.
    magnitude = np.abs(accel)
    efficiency = -(off_desired[0] + off_desired[1]) / v_d
    comfort = -(magnitude[0] + magnitude[1]) / b_safe
    gain = (lane_v[0] - lane_v[1]) / v_d
    own_change = np.zeros((n, 1, N_EGO))
    own_change[:, 0, EGO_CHANGE] += np.where(sit.mandatory, 0.0, gain - params.lane_change_cost)
    discretionary = own_change - (params.lane_change_cost * leaves)[:, :, None]
    urgency = mandatory_urgency(sit, params)
    mandatory = np.concatenate([urgency, -urgency]).reshape(N_EGO, n).T[:, None, :]
    joint = (params.gamma_eff * efficiency + params.gamma_comf * comfort + params.gamma_lc * discretionary
             + params.gamma_mlc * mandatory)
    infeasible = conflict.copy()
    infeasible[:, CHANGE_LANE, :] |= ~sit.follower_can_change[:, None]
    joint = np.where(infeasible, -np.inf, joint)
    # Eq 21: the joint maximum, ties in `solve_cooperative`'s order.
    best = np.argmax(joint.reshape(n, N_FOLLOWER * N_EGO)[:, _COOPERATIVE_ORDER], axis=1)
    ego_coop, follower_coop = _EGO_OF_CELL[best], _FOLLOWER_OF_CELL[best]

    # Eq 22 (`noncooperative_payoffs`): P (row 0) and Q (row 1) = c0 + c1 Acc + c2 ΔV (ε = δ = 0).
    payoff_c0 = np.array([[params.alpha0] * N_FOLLOWER, [(b, b) for b in params.beta0]])[:, None]
    payoff_c1 = np.array([params.alpha1_s2pm, params.beta1_s2pm])[:, None, None, None]
    payoff_c2 = np.array([params.alpha2_spm, params.beta2_spm])[:, None, None, None]
    payoff = payoff_c0 + payoff_c1 * accel + payoff_c2 * (np.abs(speed - v_d) - off_desired)
    P, Q = payoff[0], payoff[1]
    # Harsanyi (p, q) as one (N, 4, 2) weight (`follower_type_probabilities`, `ego_utilities`' stack).
    w = np.clip(np.asarray(trust_ij if type_trust is None else type_trust, dtype=float), 0.0, 1.0)[:, None, None]
    aggressive = np.array([params.aggressive_p, params.aggressive_q]).T
    yielding = np.array([params.yielding_p, params.yielding_q]).T
    design = np.array([params.cav_p, params.cav_q]).T
    cav = np.asarray(partner_is_cav, dtype=bool)
    weight = np.where(cav[:, None, None], design, (1.0 - w) * aggressive + w * yielding)
    # Eq 23 (`ego_utilities`, `solve_noncooperative`): the ego's choice (ties keep), the follower's best response.
    if params.noncoop_payoff == "as_printed":
        utility = P.sum(axis=1) + (weight * Q).sum(axis=1)
    elif params.noncoop_payoff == "expected":
        utility = (weight * P).sum(axis=1)
    else:
        raise ValueError(f"ego_utilities: unknown reading {params.noncoop_payoff!r}")
    ego_non = np.where(utility[:, EGO_CHANGE] > utility[:, EGO_KEEP], EGO_CHANGE, EGO_KEEP)
    given = Q[np.arange(n)[:, None], FOLLOWER_PREFERENCE[None, :], ego_non[:, None]]  # in tie order
    follower_non = FOLLOWER_PREFERENCE[np.argmax(given, axis=1)]

    # Eq 19 with the invitation rule picks one game per pair.
    cooperative = game_is_cooperative(trust_ij, cav, trust_ji, tau=tau)
    ego = np.where(cooperative, ego_coop, ego_non)
    return GameDecision(ego == EGO_CHANGE, np.where(cooperative, follower_coop, follower_non), cooperative, out)
