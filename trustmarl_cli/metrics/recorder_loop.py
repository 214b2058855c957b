"""The loop of `VehicleRecorder.record_decision_step`, compiled by numba: one pass over a decision step's
vehicles for what `record_lanes`, `record_zone`, `record_ttc(merge_zone_ttc(...))` and `record_encounters`
do, in their float operations and order (tests/test_recorder_kernel.py checks it bit for bit).

Imported only where an episode records; numba caches the machine code beside this file. No fast-math. Every
constant comes in as an argument; the NaN-propagating min and max are `compiled_ops`' (in the digest below).
"""

from __future__ import annotations

from trustmarl_cli.compiled import cached_jit
from trustmarl_cli.compiled_ops import nan_max, nan_min

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "a58640ec67de72b6"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit
def decision_pass(slots, corridor, x, speed, leader, leader_gap, encounter, accel, car_following_accel, bounds,
                  last_lane, lane_changes, jerk_sum, jerk_sq_sum, jerk_count, zone_last_x, zone_last_sum,
                  zone_last_sq, zone_last_count, zone_jerk_sum, zone_jerk_sq_sum, zone_steps, min_ttc,
                  merge_encounters, yields):
    """Vehicle v (slot `slots[v]`) at one decision step, into the recorder's per-slot arrays (`bounds`: the
    merge zone's start and end [m], the TTC zone's start and end [m] and the yield margin [m/s^2])."""
    zone_start, zone_end, ttc_start, ttc_end, yield_margin = bounds[0], bounds[1], bounds[2], bounds[3], bounds[4]
    for v in range(slots.shape[0]):
        s = slots[v]
        # record_lanes: a change of corridor lane since the last decision step
        previous = last_lane[s]
        if previous >= 0 and previous != corridor[v]:
            lane_changes[s] += 1
        last_lane[s] = corridor[v]
        # record_zone (interval_share_in_zone between the last decision step's x and this one's)
        x_end = x[v]
        x_start = zone_last_x[s]
        if x_start != x_start:
            x_start = x_end
        low = nan_min(x_start, x_end)
        high = nan_max(x_start, x_end)
        moved = high - low
        if moved > 1e-9:
            share = nan_max(nan_min(high, zone_end) - nan_max(low, zone_start), 0.0) / moved
        else:
            share = 1.0 if (x_end >= zone_start and x_end <= zone_end) else 0.0
        total, squares, steps = jerk_sum[s], jerk_sq_sum[s], jerk_count[s]
        zone_jerk_sum[s] += share * (total - zone_last_sum[s])
        zone_jerk_sq_sum[s] += share * (squares - zone_last_sq[s])
        zone_steps[s] += share * float(steps - zone_last_count[s])
        zone_last_x[s] = x_end
        zone_last_sum[s] = total
        zone_last_sq[s] = squares
        zone_last_count[s] = steps
        # record_ttc of merge_zone_ttc: the own-lane leader, inside the merge zone, when closing in
        leader_speed = speed[leader[v]] if leader[v] >= 0 else float("inf")
        closing = speed[v] - leader_speed
        ttc = float("inf")
        if x_end >= ttc_start and x_end <= ttc_end and closing > 1e-6:
            ttc = nan_max(leader_gap[v], 0.0) / closing
        min_ttc[s] = nan_min(min_ttc[s], ttc)
        # record_encounters
        if encounter[v]:
            merge_encounters[s] += 1
            if accel[v] < car_following_accel[v] - yield_margin:
                yields[s] += 1


@_jit
def fold_readings(prev, rows, squares, totals):
    """`rows` [m, n] consecutive steps of held readings into the running sums of Δa² (`squares`) and |Δa|
    (`totals`), each vehicle's changes added in step order from its running value; `prev` (the readings
    before the first row) ends as the last row. `VehicleRecorder._record_block`'s fold, in place."""
    for j in range(rows.shape[1]):
        last, sum_sq, sum_abs = prev[j], squares[j], totals[j]
        for k in range(rows.shape[0]):
            change = rows[k, j] - last
            sum_sq += change * change
            sum_abs += abs(change)
            last = rows[k, j]
        prev[j], squares[j], totals[j] = last, sum_sq, sum_abs
