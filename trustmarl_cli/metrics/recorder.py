"""Per-vehicle accumulators filled during the episode, indexed by vehicle slot.

Slots are handed out in departure order and never reused within an episode,
so every array grows by doubling and is updated with fancy indexing.

Jerk is sampled every simulation step (0.1 s); positions are read only at
decision steps. The merge-zone share of the jerk samples and the time in the
zone therefore come from the positions at the two decision steps around each
interval (`interval_share_in_zone`, docs/metrics.md).
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.sim.session import INVALID_READING

YIELD_MARGIN = 0.3  # slowing this much below car following counts as yielding [m/s^2]


def interval_share_in_zone(x_start: np.ndarray, x_end: np.ndarray, zone_start_m: float,
                           zone_end_m: float) -> np.ndarray:
    """Share [0, 1] of a decision interval spent in the zone [zone_start_m, zone_end_m] on the corridor axis.

    The vehicle is taken to move at constant speed from x_start to x_end over
    the interval, so the share is the part of that stretch inside the zone. A
    vehicle that did not move is in the zone for the whole interval or not at all.
    """
    low = np.minimum(x_start, x_end)
    high = np.maximum(x_start, x_end)
    moved = high - low
    overlap = np.maximum(np.minimum(high, zone_end_m) - np.maximum(low, zone_start_m), 0.0)  # = np.clip(.., 0, None)
    inside = ((x_end >= zone_start_m) & (x_end <= zone_end_m)).astype(float)
    return np.divide(overlap, moved, out=inside, where=moved > 1e-9)


def held_accelerations(accel: np.ndarray, last: np.ndarray) -> np.ndarray:
    """SUMO's readings with each missing one (INVALID_READING: a vehicle in a collision or teleporting)
    replaced by that vehicle's last reading [m/s^2].

    A missing value is no measurement: holding the last one adds no jerk, where the raw -2^30 m/s^2
    entered the jerk sums (mean RMS jerk of 10^5-10^7 m/s^3 near capacity), counted as a yield and reached
    the learned policies' observations (docs/metrics.md, 'Missing acceleration readings').
    """
    return np.where(accel <= INVALID_READING, last, accel)


READINGS_BLOCK = 16  # steps of raw readings kept before they are folded into the sums (1 s is 10) [steps]


def _grow(array: np.ndarray, size: int, fill) -> np.ndarray:
    if size <= array.size:
        return array
    grown = np.full(max(size, 2 * array.size), fill, dtype=array.dtype)
    grown[: array.size] = array
    return grown


class VehicleRecorder:
    """Jerk, merge-zone exposure, lane changes and merge events of every vehicle."""

    def __init__(self, step_length_s: float):
        self.step_length_s = step_length_s
        self.prev_accel = np.zeros(0)
        self.has_prev = np.zeros(0, dtype=bool)
        self.jerk_sum = np.zeros(0)
        self.jerk_count = np.zeros(0, dtype=np.int64)
        self.jerk_sq_sum = np.zeros(0)  # sum of jerk^2 [m^2/s^6 * steps]
        # Merge zone: jerk and steps of each decision interval weighted by its share in the zone.
        self.zone_jerk_sum = np.zeros(0)
        self.zone_jerk_sq_sum = np.zeros(0)
        self.zone_steps = np.zeros(0)  # fractional steps in the zone; times step_length_s = time in it
        self._zone_last_x = np.zeros(0)  # corridor x at the vehicle's last decision step (NaN: none yet)
        self._zone_last_sum = np.zeros(0)  # jerk totals at that step
        self._zone_last_sq = np.zeros(0)
        self._zone_last_count = np.zeros(0, dtype=np.int64)
        self.last_lane = np.zeros(0, dtype=np.int8)
        self.lane_changes = np.zeros(0, dtype=np.int64)
        self.accel_lane_entry_s = np.zeros(0)
        self.merge_time_s = np.zeros(0)
        self.merge_position_m = np.zeros(0)
        self.merge_pet_s = np.zeros(0)
        self.merge_follower_style = np.zeros(0, dtype=np.int8)
        self.min_ttc_s = np.zeros(0)
        self._aligned_slots: np.ndarray | None = None  # the active set the running sums belong to
        self._aligned_prev = np.zeros(0)
        self._aligned_sum = np.zeros(0)
        self._aligned_sq = np.zeros(0)
        self._aligned_steps = 0
        self.merge_encounters = np.zeros(0, dtype=np.int64)
        self.yields = np.zeros(0, dtype=np.int64)
        # Raw readings of the steps since the last fold (`buffer_readings`), all of one active set.
        self._buffer_slots: np.ndarray | None = None
        self._buffer = np.zeros((READINGS_BLOCK, 0))
        self._buffered = 0

    def reserve(self, n_slots: int) -> None:
        self._flush()  # folds the buffered readings first: the arrays below are resized
        self.prev_accel = _grow(self.prev_accel, n_slots, 0.0)
        self.has_prev = _grow(self.has_prev, n_slots, False)
        self.jerk_sum = _grow(self.jerk_sum, n_slots, 0.0)
        self.jerk_count = _grow(self.jerk_count, n_slots, 0)
        self.jerk_sq_sum = _grow(self.jerk_sq_sum, n_slots, 0.0)
        self.zone_jerk_sum = _grow(self.zone_jerk_sum, n_slots, 0.0)
        self.zone_jerk_sq_sum = _grow(self.zone_jerk_sq_sum, n_slots, 0.0)
        self.zone_steps = _grow(self.zone_steps, n_slots, 0.0)
        self._zone_last_x = _grow(self._zone_last_x, n_slots, np.nan)
        self._zone_last_sum = _grow(self._zone_last_sum, n_slots, 0.0)
        self._zone_last_sq = _grow(self._zone_last_sq, n_slots, 0.0)
        self._zone_last_count = _grow(self._zone_last_count, n_slots, 0)
        self.last_lane = _grow(self.last_lane, n_slots, -1)
        self.lane_changes = _grow(self.lane_changes, n_slots, 0)
        self.accel_lane_entry_s = _grow(self.accel_lane_entry_s, n_slots, np.nan)
        self.merge_time_s = _grow(self.merge_time_s, n_slots, np.nan)
        self.merge_position_m = _grow(self.merge_position_m, n_slots, np.nan)
        self.merge_pet_s = _grow(self.merge_pet_s, n_slots, np.nan)
        self.merge_follower_style = _grow(self.merge_follower_style, n_slots, -1)
        self.min_ttc_s = _grow(self.min_ttc_s, n_slots, np.inf)
        self.merge_encounters = _grow(self.merge_encounters, n_slots, 0)
        self.yields = _grow(self.yields, n_slots, 0)

    def record_accelerations(self, slots: np.ndarray, accel: np.ndarray) -> None:
        """|jerk| = |a_t - a_(t-1)| / dt per vehicle, summed over its steps (Eq 10's |da/dt|), and jerk^2.

        `accel` is one step's readings with the missing ones already held (`held_accelerations`). The
        active set changes only every few seconds, so between changes the sums live in arrays aligned with
        it (a few array operations a step) and are moved to the per-slot arrays when the set changes or
        totals are read. This is the per-step reference of `buffer_readings`, in numpy throughout.
        """
        self._fold_buffer()
        self._record_block_numpy(slots, np.asarray(accel, dtype=float)[None, :])

    def buffer_readings(self, slots: np.ndarray, raw: np.ndarray) -> None:
        """One step's raw readings of the active set `slots` (INVALID_READING where SUMO has none), kept and
        folded into the jerk sums a block of steps at a time: the same sums, bit for bit, as holding the
        missing readings and calling `record_accelerations` at every step (tests/test_buffered_readings.py),
        in one array write a step instead of six array operations (issue 17)."""
        if slots is not self._buffer_slots or self._buffered == READINGS_BLOCK:
            self._fold_buffer()
            if slots is not self._buffer_slots:
                self._buffer_slots = slots
                if self._buffer.shape[1] != slots.size:
                    self._buffer = np.empty((READINGS_BLOCK, slots.size))
        self._buffer[self._buffered] = raw
        self._buffered += 1

    def latest_accelerations(self) -> np.ndarray:
        """The last buffered step's readings, the missing ones held (`held_accelerations`) [m/s^2]."""
        if not self._buffered:
            raise ValueError("VehicleRecorder.latest_accelerations: no buffered readings")
        row = self._buffer[self._buffered - 1].copy()
        if row.size and row.min() <= INVALID_READING:
            self._fold_buffer()  # the held values come from the readings before; the last one is kept aligned
            row = self._aligned_prev.copy()
        return row

    def _fold_buffer(self) -> None:
        """Fold the buffered raw readings into the sums, as the reference does step by step: held where
        missing (a missing reading makes the reference read the last values, which flushes the sums
        there), then `record_accelerations`."""
        count, slots = self._buffered, self._buffer_slots
        if not count:
            return
        self._buffered = 0
        rows = self._buffer[:count]
        if not rows.size or rows.min() > INVALID_READING:
            self._record_block(slots, rows)
            return
        start = 0
        for k in np.flatnonzero((rows <= INVALID_READING).any(axis=1)).tolist():
            if k > start:
                self._record_block(slots, rows[start:k])
            self._record_block(slots, held_accelerations(rows[k], self.last_accelerations(slots))[None, :])
            start = k + 1
        if start < count:
            self._record_block(slots, rows[start:])

    def _record_block(self, slots: np.ndarray, rows: np.ndarray) -> None:
        """`rows` [m, n] consecutive steps of held readings of the active set `slots`, into the aligned sums.

        The same float operations as one step at a time: each change is a_t - a_(t-1), and each sum
        adds the changes in step order from its running value (a plain `sum` may add pairwise, which rounds
        differently): one compiled loop, `recorder_loop.fold_readings` (`_record_block_numpy` is its numpy
        reference, tests/test_buffered_readings.py)."""
        from trustmarl_cli.metrics.recorder_loop import fold_readings  # numba, lazily: compiled once, cached

        self._align(slots, rows[0])
        fold_readings(self._aligned_prev, rows, self._aligned_sq, self._aligned_sum)
        self._aligned_steps += rows.shape[0]

    def _align(self, slots: np.ndarray, first: np.ndarray) -> None:
        """Running sums aligned with the active set `slots` (flushing those of the last set); a vehicle's
        first reading is its own previous one (no jump from 0 at departure)."""
        if slots is not self._aligned_slots:
            self._flush()
            self._aligned_slots = slots
            self._aligned_prev = np.where(self.has_prev[slots], self.prev_accel[slots], first)
            self._aligned_sum = np.zeros(slots.size)
            self._aligned_sq = np.zeros(slots.size)
            self._aligned_steps = 0
            self.has_prev[slots] = True

    def _record_block_numpy(self, slots: np.ndarray, rows: np.ndarray) -> None:
        """`_record_block` in numpy (`np.add.accumulate` along the steps): the reference of its compiled fold."""
        self._align(slots, rows[0])
        if rows.shape[0] == 1:
            change = rows[0] - self._aligned_prev
            self._aligned_sq += change * change
            self._aligned_sum += np.abs(change, out=change)
        else:
            stacked = np.empty((rows.shape[0] + 1, slots.size))
            stacked[0] = self._aligned_prev
            stacked[1:] = rows
            change = stacked[1:] - stacked[:-1]
            terms = np.empty((rows.shape[0] + 1, 2, slots.size))  # per step: (Δa², |Δa|), after the running sums
            terms[0, 0], terms[0, 1] = self._aligned_sq, self._aligned_sum
            np.multiply(change, change, out=terms[1:, 0])
            np.abs(change, out=terms[1:, 1])
            self._aligned_sq, self._aligned_sum = np.add.accumulate(terms, axis=0)[-1]
        self._aligned_prev = rows[-1].copy()
        self._aligned_steps += rows.shape[0]

    def last_accelerations(self, slots: np.ndarray) -> np.ndarray:
        """Each vehicle's last recorded acceleration [m/s^2]; 0 for one without a reading yet."""
        self._flush()
        return np.where(self.has_prev[slots], self.prev_accel[slots], 0.0)

    def _flush(self) -> None:
        self._fold_buffer()
        slots = self._aligned_slots
        if slots is None:
            return
        self.jerk_sum[slots] += self._aligned_sum / self.step_length_s
        self.jerk_sq_sum[slots] += self._aligned_sq / self.step_length_s**2
        self.jerk_count[slots] += self._aligned_steps
        self.prev_accel[slots] = self._aligned_prev
        self._aligned_slots = None

    def record_zone(self, slots: np.ndarray, x: np.ndarray, zone_start_m: float, zone_end_m: float) -> None:
        """At a decision step: credit the merge zone with its share of each vehicle's last interval.

        The jerk samples and steps since the vehicle's previous decision step
        are weighted by `interval_share_in_zone` between its position then and
        now. At its first decision step the samples since departure count when
        it is in the zone now.
        """
        self._flush()
        total, squares, steps = self.jerk_sum[slots], self.jerk_sq_sum[slots], self.jerk_count[slots]
        last_x = self._zone_last_x[slots]
        share = interval_share_in_zone(np.where(np.isnan(last_x), x, last_x), x, zone_start_m, zone_end_m)
        self.zone_jerk_sum[slots] += share * (total - self._zone_last_sum[slots])
        self.zone_jerk_sq_sum[slots] += share * (squares - self._zone_last_sq[slots])
        self.zone_steps[slots] += share * (steps - self._zone_last_count[slots])
        self._zone_last_x[slots] = x
        self._zone_last_sum[slots] = total
        self._zone_last_sq[slots] = squares
        self._zone_last_count[slots] = steps

    def record_lanes(self, slots: np.ndarray, corridor_lane: np.ndarray) -> None:
        """Count changes of corridor lane between decision steps (edge transitions keep the corridor lane)."""
        previous = self.last_lane[slots]
        self.lane_changes[slots] += (previous >= 0) & (previous != corridor_lane)
        self.last_lane[slots] = corridor_lane

    def record_ttc(self, slots: np.ndarray, ttc_s: np.ndarray) -> None:
        """Keep each vehicle's smallest time to collision [s] (inf: never closing in)."""
        np.minimum.at(self.min_ttc_s, slots, ttc_s)

    def record_encounters(self, slots: np.ndarray, encounter: np.ndarray, accel: np.ndarray,
                          car_following_accel: np.ndarray) -> None:
        """Count merge encounters, and those in which the driver measurably slowed for the merger.

        A yield is observed when SUMO's acceleration (`accel`, this step's
        reading) lies YIELD_MARGIN below
        what IDM would do towards the real leader: the driver slowed for the
        merger, not for the car ahead. This measures behaviour, whatever caused it.
        """
        who = slots[encounter]
        self.merge_encounters[who] += 1
        self.yields[who] += accel[encounter] < car_following_accel[encounter] - YIELD_MARGIN

    def record_decision_step(self, slots: np.ndarray, corridor_lane: np.ndarray, x: np.ndarray,
                             zone: tuple[float, float], speed: np.ndarray, leader: np.ndarray,
                             leader_gap: np.ndarray, ttc_zone: tuple[float, float], encounter: np.ndarray,
                             accel: np.ndarray, car_following_accel: np.ndarray) -> None:
        """One decision step's `record_lanes`, `record_zone(slots, x, *zone)`, `record_ttc` of
        `safety.merge_zone_ttc` (own-lane `leader`/`leader_gap`, `ttc_zone` its [start, end] on x) and
        `record_encounters`, in one compiled pass (metrics/recorder_loop.py): the same arrays, bit for bit,
        as those four calls (tests/test_recorder_kernel.py), at a tenth of their numpy calls."""
        from trustmarl_cli.metrics.recorder_loop import decision_pass  # numba, lazily: compiled once, cached

        self._flush()
        bounds = np.array([zone[0], zone[1], ttc_zone[0], ttc_zone[1], YIELD_MARGIN])
        decision_pass(slots, corridor_lane, x, speed, leader, leader_gap, encounter, accel, car_following_accel,
                      bounds, self.last_lane, self.lane_changes, self.jerk_sum, self.jerk_sq_sum, self.jerk_count,
                      self._zone_last_x, self._zone_last_sum, self._zone_last_sq, self._zone_last_count,
                      self.zone_jerk_sum, self.zone_jerk_sq_sum, self.zone_steps, self.min_ttc_s,
                      self.merge_encounters, self.yields)

    def record_accel_lane_entry(self, slot: int, time_s: float) -> None:
        if np.isnan(self.accel_lane_entry_s[slot]):
            self.accel_lane_entry_s[slot] = time_s

    def record_merge(self, slot: int, time_s: float, position_m: float, pet_s: float, follower_style: int) -> None:
        self.merge_time_s[slot] = time_s
        self.merge_position_m[slot] = position_m
        self.merge_pet_s[slot] = pet_s
        self.merge_follower_style[slot] = follower_style

    def jerk_totals(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Up-to-date cumulative |jerk| sum [m/s^3 * steps] and step count of these vehicles."""
        self._flush()
        return self.jerk_sum[slots], self.jerk_count[slots]

    def mean_abs_jerk(self, n_slots: int) -> np.ndarray:
        self._flush()
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.jerk_sum[:n_slots] / self.jerk_count[:n_slots]

    def rms_jerk(self, n_slots: int) -> np.ndarray:
        """sqrt(mean of jerk^2) over each vehicle's steps [m/s^3]; NaN without steps."""
        self._flush()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(self.jerk_sq_sum[:n_slots] / self.jerk_count[:n_slots])

    def merge_zone_jerk(self, n_slots: int) -> tuple[np.ndarray, np.ndarray]:
        """Mean |jerk| and RMS jerk inside the merge zone [m/s^3]; NaN for a vehicle never seen in it."""
        steps = self.zone_steps[:n_slots]
        seen = steps > 0
        mean = np.divide(self.zone_jerk_sum[:n_slots], steps, out=np.full(n_slots, np.nan), where=seen)
        mean_sq = np.divide(self.zone_jerk_sq_sum[:n_slots], steps, out=np.full(n_slots, np.nan), where=seen)
        return mean, np.sqrt(mean_sq)

    def merge_zone_time_s(self, n_slots: int) -> np.ndarray:
        """Time spent in the merge zone [s] (0 for a vehicle never seen in it)."""
        return self.zone_steps[:n_slots] * self.step_length_s
