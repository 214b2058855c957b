"""The pair loop of `game.kernel.solve_lane_change_games_fused` (Eqs 19-23), compiled by numba.

Imported only where a game is solved (numba's import and the first compilation are not paid by commands
that solve none); numba caches the machine code beside this file, so later processes load it. numba
compiles without fast-math: every +, -, *, / rounds as numpy's does, with no fused multiply-add.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.compiled import cached_jit
from trustmarl_cli.compiled_ops import nan_max, nan_min
from trustmarl_cli.game.cooperative import EGO_PREFERENCE, FOLLOWER_PREFERENCE
from trustmarl_cli.game.situation import CHANGE_LANE, EGO_CHANGE, EGO_KEEP, N_EGO, N_FOLLOWER


# Eq 21's tie order (`cooperative.solve_cooperative`): cell k of the flat (4, 2) payoff, ego-major, is
# Table 1 cell (FOLLOWER_PREFERENCE[k % 4], EGO_PREFERENCE[k // 4]), at flat index row * 2 + column.
_COOPERATIVE_ORDER = (FOLLOWER_PREFERENCE[None, :] * N_EGO + EGO_PREFERENCE[:, None]).ravel()
_EGO_OF_CELL = np.repeat(EGO_PREFERENCE, N_FOLLOWER)
_FOLLOWER_OF_CELL = np.tile(FOLLOWER_PREFERENCE, N_EGO)

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "cf72974d9897997c"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit
def _min_quadratic(c0, c1, c2, horizon, horizon_sq):
    """`situation.min_quadratic_on_horizon` of one margin: min over t in [0, H] of c0 + c1 t + c2 t^2."""
    vertex = 0.0
    if c2 > 0.0:
        vertex = nan_min(nan_max(-c1 / (2.0 * c2), 0.0), horizon)
    at_vertex = c0 + c1 * vertex + c2 * (vertex * vertex)
    at_end = c0 + c1 * horizon + c2 * horizon_sq
    return nan_min(nan_min(c0, at_end), at_vertex)


@_jit
def solve_pairs(v_e_all, v_f_all, rear_gap_all, front_gap_all, leader_v_all, own_gap_all, own_leader_v_all,
                mandatory_all, to_end_all, can_change_all, lane_end_all, trust_ij, trust_ji, type_w, cav, anchors,
                beta0, scalars, as_printed, motion, cells, lanes, flags, response):
    """Eqs 19-23 for every pair into the output arrays (`kernel.solve_lane_change_games_fused` prepares them).
    Each sum adds in the reference's order: numpy's sum over Table 1's four rows adds them one by one."""
    h, v_d, b_safe, scan, decel, accel_max = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4], scalars[5]
    min_gap, t_gap, ttc, h_sq = scalars[6], scalars[7], scalars[8], scalars[9]
    lc_cost, urgency_range = scalars[10], scalars[11]
    g_eff, g_comf, g_lc, g_mlc = scalars[12], scalars[13], scalars[14], scalars[15]
    alpha0_change, alpha0_keep, alpha1, alpha2 = scalars[16], scalars[17], scalars[18], scalars[19]
    beta1, beta2, tau = scalars[20], scalars[21], scalars[22]
    accel, speed_end, conflict, leaves = motion[:2], motion[2:], cells[0], cells[1]
    coop_order, ego_of_cell, follower_of_cell, follower_preference = (_COOPERATIVE_ORDER, _EGO_OF_CELL,
                                                                      _FOLLOWER_OF_CELL, FOLLOWER_PREFERENCE)
    a_plan = np.empty(N_FOLLOWER)
    joint = np.empty(N_FOLLOWER * N_EGO)
    q_cell = np.empty((N_FOLLOWER, N_EGO))
    sum_p = np.empty(N_EGO)
    utility = np.empty(N_EGO)  # Eq 23's ego utility of each column
    sum_wq = np.empty(N_EGO)
    for i in range(v_e_all.shape[0]):
        v_e, v_f, mandatory, can_change = v_e_all[i], v_f_all[i], mandatory_all[i], can_change_all[i]
        # `lane_speed` of the target and the current lane [m/s]
        lane_t = nan_min(leader_v_all[i], v_d) if front_gap_all[i] < scan else v_d
        lane_c = nan_min(own_leader_v_all[i], v_d) if own_gap_all[i] < scan else v_d
        lanes[0, i] = lane_t
        lanes[1, i] = lane_c
        # `planned_ego_accel` [m/s^2]
        toward_t = nan_min(nan_max((lane_t - v_e) / h, -decel), accel_max)
        toward_c = nan_min(nan_max((lane_c - v_e) / h, -decel), accel_max)
        keep = nan_min(toward_c, nan_max(lane_end_all[i], -b_safe)) if mandatory else toward_c
        floor = -v_e / h
        a_change = nan_max(toward_t, floor)
        a_keep = nan_max(keep, floor)
        lanes[2, i] = a_change
        lanes[3, i] = a_keep
        # `planned_follower_accel`: +a, 0, -b (not below a stop within H), 0 per Table 1 row [m/s^2]
        a_plan[0] = 0.0 + accel_max
        a_plan[1] = 0.0
        a_plan[2] = nan_max(-decel, -v_f / h)
        a_plan[3] = 0.0

        # `front_is_safe`: the ego behind the target-lane leader, who holds its speed
        no_follower, no_leader = np.isinf(rear_gap_all[i]), np.isinf(front_gap_all[i])
        g = 1.0e9 if no_leader else front_gap_all[i]
        v_l = v_e if no_leader else leader_v_all[i]
        room, closing, c2 = g - min_gap, v_l - v_e, 0.5 * (-0.0 - a_change)
        front_safe = no_leader or (
            _min_quadratic(room - t_gap * v_e, closing - t_gap * a_change, c2, h, h_sq) >= 0.0
            and _min_quadratic(room - ttc * (v_e - v_l), closing - ttc * (a_change - 0.0), c2, h, h_sq) >= 0.0)
        # `rear_is_safe` per Table 1 row (the follower behind the ego), `predict_outcomes`, Eqs 20 and 22
        g = 1.0e9 if no_follower else rear_gap_all[i]
        room, closing = g - min_gap, v_e - v_f
        closeness = nan_min(nan_max(1.0 - to_end_all[i] / urgency_range, 0.0), 1.0)
        urgency = 0.5 + 0.5 * closeness if mandatory else 0.0  # `mandatory_urgency`
        gain_change = 0.0 + (0.0 if mandatory else (lane_t - lane_c) / v_d - lc_cost)
        w = nan_min(nan_max(type_w[i], 0.0), 1.0)
        for row in range(N_FOLLOWER):
            a_f = a_plan[row]
            c2 = 0.5 * (a_change - a_f)
            rear_safe = no_follower or (
                _min_quadratic(room - t_gap * v_f, closing - t_gap * a_f, c2, h, h_sq) >= 0.0
                and _min_quadratic(room - ttc * (v_f - v_e), closing - ttc * (a_f - a_change), c2, h, h_sq) >= 0.0)
            leaves_row = row == CHANGE_LANE and can_change
            rear_ok = leaves_row or rear_safe
            conflict_change = (not front_safe) or (not rear_ok)
            accel[0, i, row, EGO_CHANGE] = -b_safe if conflict_change else a_change
            accel[0, i, row, EGO_KEEP] = a_keep
            accel[1, i, row, EGO_CHANGE] = -b_safe if not rear_ok else a_f
            accel[1, i, row, EGO_KEEP] = a_f
            conflict[i, row, EGO_CHANGE] = conflict_change
            leaves[i, row, EGO_CHANGE] = leaves_row
            leaves[i, row, EGO_KEEP] = leaves_row
            for col in range(N_EGO):
                acc_e, acc_f = accel[0, i, row, col], accel[1, i, row, col]
                end_e = nan_max(v_e + acc_e * h, 0.0)
                end_f = nan_max(v_f + acc_f * h, 0.0)
                speed_end[0, i, row, col] = end_e
                speed_end[1, i, row, col] = end_f
                off_e, off_f = abs(end_e - v_d), abs(end_f - v_d)  # |v' - v_d| of Eq 20 and of Eq 22's ΔV [m/s]
                # Eq 20: R_eff, R_comf, R_lc, R_mlc; -inf where unsafe or infeasible
                own_change = gain_change if col == EGO_CHANGE else 0.0
                discretionary = own_change - lc_cost * (1.0 if leaves_row else 0.0)
                mandatory_pay = urgency if col == EGO_CHANGE else -urgency
                value = (g_eff * (-(off_e + off_f) / v_d) + g_comf * (-(abs(acc_e) + abs(acc_f)) / b_safe)
                         + g_lc * discretionary + g_mlc * mandatory_pay)
                infeasible = (col == EGO_CHANGE and conflict_change) or (row == CHANGE_LANE and not can_change)
                joint[row * N_EGO + col] = -np.inf if infeasible else value
                # Eq 22: P and Q = c0 + c1 Acc + c2 ΔV (ε = δ = 0); the Harsanyi weight of the follower's type
                p = ((alpha0_change if col == EGO_CHANGE else alpha0_keep) + alpha1 * acc_e
                     + alpha2 * (abs(v_e - v_d) - off_e))
                q = beta0[row] + beta1 * acc_f + beta2 * (abs(v_f - v_d) - off_f)
                q_cell[row, col] = q
                weight = (anchors[2, row, col] if cav[i]
                          else (1.0 - w) * anchors[0, row, col] + w * anchors[1, row, col])
                term_p = p if as_printed else weight * p
                if row == 0:
                    sum_p[col] = term_p
                    sum_wq[col] = weight * q
                else:
                    sum_p[col] = sum_p[col] + term_p
                    sum_wq[col] = sum_wq[col] + weight * q
        # Eq 21: the joint maximum, ties in `solve_cooperative`'s order (numpy's argmax: the first maximum)
        best = _argmax_at(joint, coop_order)
        # Eq 23 (`ego_utilities`, `solve_noncooperative`): the ego's choice (ties keep), the follower's best response
        for col in range(N_EGO):
            utility[col] = sum_p[col] + sum_wq[col] if as_printed else sum_p[col]
        ego_non = EGO_CHANGE if utility[EGO_CHANGE] > utility[EGO_KEEP] else EGO_KEEP
        best_row = 0
        for k in range(N_FOLLOWER):
            value = q_cell[follower_preference[k], ego_non]
            if value != value:
                best_row = k
                break
            if value > q_cell[follower_preference[best_row], ego_non]:
                best_row = k
        # Eq 19 with the invitation rule picks one game per pair (`solve.game_is_cooperative`)
        accepts = trust_ji[i] != trust_ji[i] or trust_ji[i] >= tau
        coop = cav[i] and trust_ij[i] >= tau and accepts
        flags[1, i] = coop
        ego = ego_of_cell[best] if coop else ego_non
        flags[0, i] = ego == EGO_CHANGE
        response[i] = follower_of_cell[best] if coop else follower_preference[best_row]


@_jit
def _argmax_at(values, order):
    """np.argmax(values[order]): the first maximum, or the first NaN."""
    best = 0
    for k in range(order.shape[0]):
        value = values[order[k]]
        if value != value:
            return k
        if value > values[order[best]]:
            best = k
    return best
