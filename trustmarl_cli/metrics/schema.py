"""Arrow schemas of the Parquet tables (definitions in docs/metrics.md).

Partition keys (method, penetration, density, seed) live in the hive path
`<table>/method=<m>/penetration=<p>/density=<d>/seed=<s>/<job_id>.parquet`,
not inside the files, so pandas, duckdb and polars read the folder directly.
"""

from __future__ import annotations

import pyarrow as pa

PARTITION_SCHEMA = pa.schema(
    [
        ("method", pa.string()),
        ("penetration", pa.float64()),
        ("density", pa.float64()),
        ("seed", pa.int64()),
    ]
)

EPISODES_SCHEMA = pa.schema(
    [
        ("job_id", pa.string()),
        ("scenario_hash", pa.string()),
        ("code_version", pa.string()),
        ("sumo_version", pa.string()),
        ("wall_time_s", pa.float64()),
        ("warmup_s", pa.float64()),
        ("duration_s", pa.float64()),
        ("simulated_s", pa.float64()),
        ("n_vehicles", pa.int64()),
        ("n_vehicles_hv", pa.int64()),
        ("n_vehicles_cav", pa.int64()),
        ("n_unfinished", pa.int64()),
        ("n_merges", pa.int64()),
        ("n_collisions", pa.int64()),
        ("n_conflicts", pa.int64()),
        ("n_teleports", pa.int64()),
        ("n_emergency_brakings", pa.int64()),
        ("collision_rate_pct", pa.float64()),
        ("mean_travel_time_s", pa.float64()),
        ("mean_travel_time_hv_s", pa.float64()),
        ("mean_travel_time_cav_s", pa.float64()),
        ("mean_abs_jerk_mps3", pa.float64()),
        ("mean_abs_jerk_hv_mps3", pa.float64()),
        ("mean_abs_jerk_cav_mps3", pa.float64()),
        ("mean_merge_wait_s", pa.float64()),
        ("mainline_throughput_vph", pa.float64()),
    ]
)

VEHICLES_SCHEMA = pa.schema(
    [
        ("job_id", pa.string()),
        ("vehicle_id", pa.string()),
        ("vtype", pa.string()),  # "hv" or "cav"
        ("origin", pa.string()),  # "mainline" or "ramp"
        ("style", pa.string()),  # "cooperative" | "normal" | "aggressive" | "cav"
        ("depart_s", pa.float64()),
        ("arrival_s", pa.float64()),  # NaN when unfinished
        ("finished", pa.bool_()),
        ("travel_time_s", pa.float64()),  # NaN when unfinished
        ("mean_abs_jerk_mps3", pa.float64()),
        ("n_lane_changes", pa.int64()),
        ("n_merge_encounters", pa.int64()),  # decision steps with a merger beside or just ahead
        ("n_yields", pa.int64()),  # of those, steps where the driver slowed below car following
        ("merge_position_m", pa.float64()),  # along the acceleration lane; NaN for mainline vehicles
        ("merge_time_s", pa.float64()),
        ("merge_wait_s", pa.float64()),  # time on the acceleration lane before merging
        ("merge_follower_style", pa.string()),  # style of the new follower at the merge, "" if none
        ("min_ttc_s", pa.float64()),  # in the merge zone; NaN when never closing in on anyone
        ("merge_pet_s", pa.float64()),
        ("conflict", pa.bool_()),
        ("collision", pa.bool_()),
    ]
)

FLOWS_SCHEMA = pa.schema(
    [
        ("job_id", pa.string()),
        ("group", pa.string()),  # "upstream" | "bottleneck" | "ramp" | "downstream"
        ("begin_s", pa.float64()),
        ("end_s", pa.float64()),
        ("flow_vph", pa.float64()),
        ("mean_speed_mps", pa.float64()),
        ("occupancy_pct", pa.float64()),
    ]
)

TABLE_SCHEMAS: dict[str, pa.Schema] = {
    "episodes": EPISODES_SCHEMA,
    "vehicles": VEHICLES_SCHEMA,
    "flows": FLOWS_SCHEMA,
}
