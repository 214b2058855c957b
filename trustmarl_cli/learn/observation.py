"""Observations of Eq 14 and lateral action masks, vectorized over every CAV of a decision step.

o_i = [ego, local, group, game] (Section 4.1.1, plus the trust values towards the slotted
neighbours and the game module's recommendation asked for by issue 8). Everything is scaled to
O(1) by the constants below. numpy only: the environment and the controllers build
observations without importing torch.

Corridor lanes (traffic/human_driver.py): 0 ramp and acceleration lane, 1 right, 2 left mainline.
Lateral action indices of the learners: 0 keep, 1 left (+1 lane), 2 right (-1 lane);
`to_lateral_codes` / `to_action_indices` map them to and from the project's KEEP/LEFT/RIGHT codes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from trustmarl_cli.learn.config import ObservationLayout
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    KEEP,
    LEFT,
    LEFT_LANE,
    RIGHT,
    RoadState,
    lane_change_direction,
)

SPEED_SCALE_MPS = 30.0  # v_desired of Table 2: speeds and mean speeds are divided by it [m/s]
ACCEL_SCALE_MPS2 = 1.5  # IDM comfortable deceleration b of Table 2: accelerations are divided by it [m/s^2]
DV_SCALE_MPS = 10.0  # relative speeds Δv are divided by it [m/s]
ROUTE_SCALE_M = 500.0  # distance to the end of the acceleration lane is divided by it [m]
ROUTE_CLIP = 2.0  # ... and clipped to ±this (±1 km) [-]
DENSITY_SCALE_VPKM = 100.0  # densities are divided by it [veh/km]
N_LANES = 3  # corridor lanes 0-2

# Neighbour slots of the local block (leader and follower in the own, left and right lane).
SLOTS = ("own_leader", "own_follower", "left_leader", "left_follower", "right_leader", "right_follower")
SLOT_FEATURES = ("dx", "dv", "present", "trust", "is_cav")
N_EGO = 8  # speed, accel, lane one-hot (3), route distance, on-ramp, still-to-merge
N_GROUP = 4  # density and mean speed, upstream and downstream

OBSERVATION_LAYOUT = ObservationLayout(
    blocks=(("ego", N_EGO), ("local", len(SLOTS) * len(SLOT_FEATURES)), ("group", N_GROUP), ("game", 1)),
    version="1",
)

_CODE_OF_INDEX = np.array([KEEP, LEFT, RIGHT], dtype=np.int8)

TrustLookup = Callable[[np.ndarray, np.ndarray], np.ndarray]


def to_lateral_codes(action_index) -> np.ndarray:
    """Action indices (0 keep, 1 left, 2 right) -> the project's lateral codes (KEEP 0, LEFT +1, RIGHT -1)."""
    return _CODE_OF_INDEX[np.asarray(action_index, dtype=np.int64)]


def to_action_indices(lateral_code) -> np.ndarray:
    """The project's lateral codes (KEEP 0, LEFT +1, RIGHT -1) -> action indices (0 keep, 1 left, 2 right)."""
    code = np.asarray(lateral_code)
    return np.where(code == LEFT, 1, np.where(code == RIGHT, 2, 0)).astype(np.int64)


def lateral_mask(road: RoadState, cav_index: np.ndarray) -> np.ndarray:
    """Allowed lateral actions per CAV, bool [n_cav, 3] in index order (keep, left, right).

    Keep is always allowed. The allowed change is the one `lane_change_direction` gives the
    human drivers: left from the right lane anywhere or from the acceleration lane along it,
    right from the left lane; nobody enters the acceleration lane (entry-only), nobody goes
    left of lane 2 or right of lane 0.
    """
    cav_index = np.asarray(cav_index, dtype=np.int64)
    direction = lane_change_direction(road)[cav_index]
    return np.stack([np.ones(cav_index.size, dtype=bool), direction == LEFT, direction == RIGHT], axis=1)


_LANE_BLOCKS = (0, +1, -1)  # the local block's lane order: own, left, right (SLOTS)


def _slot_features(road: RoadState, cav: np.ndarray, scan_range_m: float, is_cav: np.ndarray,
                   trust_between: TrustLookup) -> np.ndarray:
    """[n_cav, 6 * 5]: the leader and the follower in the own, left and right lane of each CAV
    (SLOTS order), each (dx, dv, present, trust, is_cav).

    dx is the bumper-to-bumper gap over d_s, positive ahead and negative behind; a slot is
    present when the neighbour's front bumper is within d_s of the ego's. An empty slot reads
    dx = ±1 (free to the edge of the scan range), dv = trust = is_cav = 0. All 6 slots of
    all CAVs are one neighbour query and one trust lookup.
    """
    n = cav.size
    rows = np.tile(cav, len(_LANE_BLOCKS))
    target = road.lane[rows] + np.repeat(_LANE_BLOCKS, n)
    near = road.index.neighbors_of(rows, target)
    # [2, 3n]: leader then follower, for (lane block, CAV) in block-major order
    who = np.stack([near.leader, near.follower])
    gap = np.stack([near.leader_gap, near.follower_gap])
    sign = np.array([[1.0], [-1.0]])
    safe = np.maximum(who, 0)
    present = (who >= 0) & (np.abs(road.x[safe] - road.x[rows]) <= scan_range_m)
    out = np.zeros((2, rows.size, len(SLOT_FEATURES)))
    out[..., 0] = np.where(present, sign * np.minimum(gap, scan_range_m) / scan_range_m, sign)
    out[..., 1] = np.where(present, (road.speed[safe] - road.speed[rows]) / DV_SCALE_MPS, 0.0)
    out[..., 2] = present
    kind, at = np.nonzero(present)
    if kind.size:
        out[kind, at, 3] = trust_between(rows[at], who[kind, at])
    out[..., 4] = present & is_cav[safe]
    # (kind, block, cav, feature) -> (cav, block, kind, feature): SLOTS order per CAV
    return out.reshape(2, len(_LANE_BLOCKS), n, -1).transpose(2, 1, 0, 3).reshape(n, len(SLOTS) * len(SLOT_FEATURES))


def _group_features(road: RoadState, cav: np.ndarray, scan_range_m: float) -> np.ndarray:
    """[n_cav, 4]: density and mean speed of every vehicle (all lanes) upstream [x-d_s, x) and
    downstream (x, x+d_s] of each CAV. An empty side reads density 0 and the ego's own speed."""
    order = np.argsort(road.x, kind="stable")
    xs = road.x[order]
    speed_cumsum = np.concatenate([[0.0], np.cumsum(road.speed[order])])
    x = road.x[cav]
    n = cav.size
    left = np.searchsorted(xs, np.concatenate([x - scan_range_m, x]), side="left")
    right = np.searchsorted(xs, np.concatenate([x, x + scan_range_m]), side="right")
    lo = np.stack([left[:n], right[:n]])  # [side, cav]: upstream, downstream
    hi = np.stack([left[n:], right[n:]])
    count = hi - lo
    mean_speed = np.where(count > 0, (speed_cumsum[hi] - speed_cumsum[lo]) / np.maximum(count, 1), road.speed[cav])
    per_km = 1000.0 / scan_range_m
    return np.stack([count * per_km / DENSITY_SCALE_VPKM, mean_speed / SPEED_SCALE_MPS], axis=-1) \
        .transpose(1, 0, 2).reshape(n, N_GROUP)


def build_observations(road: RoadState, accel: np.ndarray, cav_index: np.ndarray, is_cav: np.ndarray,
                       trust_between: TrustLookup, game_recommendation: np.ndarray,
                       scan_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq 14 observations and lateral masks of every CAV: (obs float32 [n_cav, D], mask bool [n_cav, 3]).

    road: every vehicle of the step; accel: every vehicle's acceleration [m/s^2]; cav_index:
    the CAVs' rows in the vehicle arrays; is_cav: bool per vehicle; trust_between(i, j): T_ij for
    vehicle-row arrays (T(0) = 0.5 for pairs never met; e.g. `TrustView.between`);
    game_recommendation: per CAV, the lateral code the game module would approve (-1, 0, +1;
    zeros when there is none); scan_range_m: d_s [m]. D = OBSERVATION_LAYOUT.dim.
    """
    cav = np.asarray(cav_index, dtype=np.int64)
    n = cav.size
    is_cav = np.asarray(is_cav, dtype=bool)
    lane = road.lane[cav]
    x = road.x[cav]

    ego = np.zeros((n, N_EGO))
    ego[:, 0] = road.speed[cav] / SPEED_SCALE_MPS
    ego[:, 1] = np.asarray(accel, dtype=float)[cav] / ACCEL_SCALE_MPS2
    ego[np.arange(n), 2 + np.clip(lane, 0, N_LANES - 1)] = 1.0
    ego[:, 5] = np.clip((road.accel_lane_end_x - x) / ROUTE_SCALE_M, -ROUTE_CLIP, ROUTE_CLIP)
    ego[:, 6] = (lane == ACCEL_LANE) & (x < road.merge_start_x)  # on the ramp proper
    ego[:, 7] = lane == ACCEL_LANE  # still to merge

    local = _slot_features(road, cav, scan_range_m, is_cav, trust_between)
    group = _group_features(road, cav, scan_range_m)
    game = np.asarray(game_recommendation, dtype=float).reshape(n, 1)

    obs = np.concatenate([ego, local, group, game], axis=1).astype(np.float32)
    return obs, lateral_mask(road, cav)


def critic_neighbours(x_cav: np.ndarray, scan_range_m: float, max_neighbours: int) -> np.ndarray:
    """For each CAV, the other CAVs within d_s (any lane), nearest first: int64 [n_cav, M],
    positions in the CAV order, -1 where fewer than M are in range. The centralized critic
    pools their observations and actions."""
    x = np.asarray(x_cav, dtype=float)
    n = x.size
    if n == 0:
        return np.full((0, max_neighbours), -1, dtype=np.int64)
    dist = np.abs(x[:, None] - x[None, :])
    np.fill_diagonal(dist, np.inf)
    dist[dist > scan_range_m] = np.inf
    m = min(max_neighbours, n)
    nearest = np.argsort(dist, axis=1, kind="stable")[:, :m]
    found = np.isfinite(np.take_along_axis(dist, nearest, axis=1))
    out = np.full((n, max_neighbours), -1, dtype=np.int64)
    out[:, :m] = np.where(found, nearest, -1)
    return out
