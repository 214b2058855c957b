"""The report builds from a small synthetic results folder (issue 2 section 7, issue 4 section 3).

The folder has 2 methods x penetrations 0/30/70 x densities 300/900 x seeds 0-2,
with one cell missing, one cell with a single seed, a corrupted file, a foreign
Parquet file, a failure record, and hidden or `_` entries that must be ignored.
The report is built once per module: rendering dominates the run time.
"""

from __future__ import annotations

import math

import matplotlib.image
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from trustmarl_cli.errors import ResultsError
from trustmarl_cli.metrics.schema import EPISODES_SCHEMA, FLOWS_SCHEMA
from trustmarl_cli.report import build_report, load_table
from trustmarl_cli.report.figures import plot_flows
from trustmarl_cli.report.stats import (
    JERK_METRIC,
    JERK_READING,
    METRICS,
    ci_half_width,
    t_quantile,
    zero_penetration_differs,
)

METHODS = ["human", "rule-based"]
PENETRATIONS = [0, 30, 70]
DENSITIES = [300, 900]
SEEDS = [0, 1, 2]
MISSING_CELL = ("rule-based", 70, 300)
SINGLE_SEED_CELL = ("human", 70, 900)
HAND_CELL = ("rule-based", 30, 900)
HAND_COLLISIONS = {0: 4.0, 1: 5.0, 2: 9.0}  # mean 6, s = sqrt(7)
T_95_DF2 = 2.919986  # Student t, q = 0.95, 2 degrees of freedom (printed tables)


def _episode_values(method: str, penetration: float, density: float, seed: int) -> dict[str, float]:
    """Deterministic metrics; at 0 % they do not depend on the method (same traffic)."""
    effect = 0.0 if penetration == 0 else (1.0 if method == "rule-based" else 2.0) * penetration / 100
    collisions = 10.0 + density / 300 - 3.0 * effect + seed * 0.5
    if (method, penetration, density) == HAND_CELL:
        collisions = HAND_COLLISIONS[seed]
    return {
        "collision_rate_pct": collisions,
        "mean_travel_time_s": 600.0 + density / 10 - 20.0 * effect + seed,
        "mean_merge_zone_rms_jerk_mps3": 1.5 - 0.3 * effect + 0.01 * seed,
        "mean_delay_s": 20.0 + density / 100 - 10.0 * effect + seed,
    }


def _row(schema: pa.Schema, values: dict) -> dict:
    defaults = {pa.string(): "x", pa.float64(): 1.0, pa.int64(): 1}
    return {field.name: values.get(field.name, defaults[field.type]) for field in schema}


def _write(root, table: str, method: str, penetration, density, seed: int, name: str, data: pa.Table) -> None:
    partition = f"method={method}/penetration={penetration:g}/density={density:g}/seed={seed}"
    folder = root / table / partition
    folder.mkdir(parents=True, exist_ok=True)
    pq.write_table(data, folder / f"{name}.parquet")


def _flows(job_id: str, density: float, groups=("upstream", "bottleneck", "ramp", "downstream"), shift=0.0):
    rows = [
        _row(FLOWS_SCHEMA, {"job_id": job_id, "group": group, "begin_s": 60.0 * i, "end_s": 60.0 * (i + 1),
                            "flow_vph": density * (0.2 if group == "ramp" else 0.8) + (10 + shift) * i})
        for group in groups
        for i in range(5)
    ]
    return pa.Table.from_pylist(rows, schema=FLOWS_SCHEMA)


def make_results(root) -> None:
    for method in METHODS:
        for penetration in PENETRATIONS:
            for density in DENSITIES:
                cell = (method, penetration, density)
                if cell == MISSING_CELL:
                    continue
                for seed in SEEDS[:1] if cell == SINGLE_SEED_CELL else SEEDS:
                    job_id = f"{method}-{penetration}-{density}-{seed}"
                    values = _episode_values(method, penetration, density, seed) | {"job_id": job_id}
                    episode = pa.Table.from_pylist([_row(EPISODES_SCHEMA, values)], schema=EPISODES_SCHEMA)
                    _write(root, "episodes", method, penetration, density, seed, job_id, episode)
                    flows = _flows(job_id, density, shift=5.0 * METHODS.index(method) + seed)
                    _write(root, "flows", method, penetration, density, seed, job_id, flows)
    bad = root / "episodes" / "method=human" / "penetration=30" / "density=300" / "seed=9"
    bad.mkdir(parents=True)
    (bad / "corrupt.parquet").write_bytes(np.random.default_rng(0).bytes(512))
    _write(root, "episodes", "human", 30, 300, 8, "foreign", pa.table({"foo": [1, 2], "bar": ["a", "b"]}))
    (root / "_failures").mkdir()
    (root / "_failures" / "rule-based-70-300-0.json").write_text('{"error": "boom"}')
    (root / "_jobs").mkdir()
    (root / "_jobs" / "stray.parquet").write_bytes(b"not parquet")
    (bad.parent / "seed=0" / ".partial.parquet").write_bytes(b"half a file")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("results")
    make_results(root)
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    out = tmp_path_factory.mktemp("out") / "report"
    report = build_report(root, out)
    after = sorted(p.relative_to(root) for p in root.rglob("*"))
    return root, out, report, before, after


def test_report_lists_every_cell_with_the_missing_one(built):
    _, out, report, _, _ = built
    assert report == out / "report.md"
    text = report.read_text(encoding="utf-8")
    method, penetration, density = MISSING_CELL
    assert f"| {method} | {penetration} | {density} | 0 | missing | missing | missing | missing |" in text
    assert "11 of 12 with data, 1 missing" in text
    assert "![" in text and "(metrics_grid.png)" in text and "(flows.png)" in text
    assert "all methods (0 % CAV, same traffic)" in text
    assert "Failed jobs: 1" in text
    assert "± n/a" in text  # the single-seed cell has no interval


def test_cells_csv_matches_hand_computed_mean_and_ci(built):
    _, out, _, _, _ = built
    cells = pd.read_csv(out / "cells.csv")
    assert len(cells) == len(METHODS) * len(PENETRATIONS) * len(DENSITIES)
    method, penetration, density = HAND_CELL
    row = cells[(cells["method"] == method) & (cells["penetration"] == penetration) & (cells["density"] == density)]
    assert len(row) == 1
    row = row.iloc[0]
    assert row["n_seeds"] == 3
    assert row["collision_rate_pct_mean"] == pytest.approx(6.0)
    expected_half_width = T_95_DF2 * math.sqrt(7.0) / math.sqrt(3.0)  # t * s / sqrt(n)
    assert row["collision_rate_pct_ci_half_width"] == pytest.approx(expected_half_width, rel=1e-6)
    missing = cells[(cells["method"] == MISSING_CELL[0]) & (cells["penetration"] == MISSING_CELL[1])
                    & (cells["density"] == MISSING_CELL[2])].iloc[0]
    assert bool(missing["missing"]) and missing["n_seeds"] == 0 and math.isnan(missing["mean_travel_time_s_mean"])


def test_report_states_its_jerk_reading_and_shows_delay(built):
    _, out, report, _, _ = built
    text = report.read_text(encoding="utf-8")
    assert f"Jerk row: {JERK_READING}" in text
    assert "| Merge-zone RMS jerk (m/s³) | Mean delay (s) |" in text  # the cell table's last two columns
    assert METRICS[JERK_METRIC].startswith("Merge-zone RMS jerk")  # the figure's axis label names the reading
    cells = pd.read_csv(out / "cells.csv")
    row = cells[(cells["method"] == "human") & (cells["penetration"] == 0) & (cells["density"] == 900)].iloc[0]
    assert row[f"{JERK_METRIC}_mean"] == pytest.approx(1.51)  # seeds 0-2: 1.5 + 0.01 * seed
    assert row["mean_delay_s_mean"] == pytest.approx(30.0)  # 20 + 900 / 100 + mean seed 1


@pytest.mark.parametrize("name", ["metrics_grid.png", "flows.png"])
def test_figures_are_readable_pngs(built, name):
    _, out, _, _, _ = built
    path = out / name
    assert path.stat().st_size > 0
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200 and image.shape[2] in (3, 4)
    assert image[..., :3].std() > 0.01  # not a blank canvas


def test_corrupted_and_foreign_files_are_named_in_warnings(built):
    root, _, report, _, _ = built
    text = report.read_text(encoding="utf-8")
    assert "corrupt.parquet" in text and "foreign.parquet" in text
    warnings: list[str] = []
    episodes = load_table(root, "episodes", warnings_out=warnings)
    assert len(warnings) == 2
    assert any("corrupt.parquet" in w and "not a readable Parquet file" in w for w in warnings)
    assert any("foreign.parquet" in w and "lacks column" in w for w in warnings)
    assert all("run `trustmarl run <matrix> --out" in w and "trustmarl verify" in w for w in warnings)
    assert set(episodes["seed"]) == set(SEEDS)  # skipped and ignored files add no rows
    assert {"method", "penetration", "density", "seed"} <= set(episodes.columns)
    assert episodes["penetration"].dtype == np.float64 and episodes["seed"].dtype == np.int64


def test_report_writes_nothing_outside_its_folder(built):
    _, _, _, before, after = built
    assert before == after


def test_empty_results_folder_raises_results_error(tmp_path):
    with pytest.raises(ResultsError) as info:
        build_report(tmp_path, tmp_path / "report")
    message = str(info.value)
    assert str(tmp_path) in message and "\n" not in message
    assert not (tmp_path / "report").exists()


def test_missing_results_folder_raises_results_error(tmp_path):
    with pytest.raises(ResultsError, match="does not exist"):
        load_table(tmp_path / "nope", "episodes")


def test_t_quantile_and_half_width():
    for df, expected in [(1, 6.313752), (2, 2.919986), (9, 1.833113), (29, 1.699127)]:
        assert t_quantile(0.95, df) == pytest.approx(expected, abs=1e-6)
    assert math.isnan(ci_half_width([3.0]))
    assert math.isnan(ci_half_width([3.0, float("nan")]))
    assert ci_half_width([4.0, 5.0, 9.0]) == pytest.approx(T_95_DF2 * math.sqrt(7 / 3), rel=1e-6)


def test_methods_that_differ_at_zero_penetration_are_detected():
    rows = [
        {"method": m, "penetration": 0.0, "density": 300.0, "seed": s, "collision_rate_pct": 1.0 + s + shift,
         "mean_travel_time_s": 600.0, "mean_merge_zone_rms_jerk_mps3": 1.0, "mean_delay_s": 5.0}
        for m, shift in [("a", 0.0), ("b", 0.0)]
        for s in (0, 1)
    ]
    same = pd.DataFrame(rows)
    assert not zero_penetration_differs(same)
    differ = same.copy()
    differ.loc[differ["method"] == "b", "collision_rate_pct"] += 0.5
    assert zero_penetration_differs(differ)


def test_flow_plot_tolerates_a_missing_group(tmp_path):
    table = _flows("job", 900.0, groups=("upstream", "bottleneck", "downstream")).to_pandas()
    flows = table.assign(method="human", penetration=70.0, density=900.0, seed=0)
    path = plot_flows(flows, tmp_path / "flows.png", density=900.0, penetration=70.0)
    assert matplotlib.image.imread(path).shape[0] > 0


def test_rolling_weighted_mean_pools_neighbouring_intervals_by_weight():
    from trustmarl_cli.report.stats import rolling_weighted_mean

    values = np.array([1.0, 0.0, np.nan, 0.5])
    weights = np.array([3.0, 1.0, 5.0, 2.0])
    smooth = rolling_weighted_mean(values, weights, 3)
    # centred windows: [1,0] -> (3*1 + 1*0)/4; [1,0,nan] -> 3/4; [0,nan,0.5] -> (0 + 1)/3; [nan,0.5] -> 0.5
    np.testing.assert_allclose(smooth, [0.75, 0.75, 1.0 / 3.0, 0.5])
    assert np.isnan(rolling_weighted_mean(np.array([np.nan]), np.array([1.0]), 3)[0])
    short = rolling_weighted_mean(np.array([0.2, 0.4]), np.array([1.0, 1.0]), 5)  # window longer than the series
    np.testing.assert_allclose(short, [0.3, 0.3])


def test_reductions_vs_baseline_pair_runs_by_penetration_and_seed():
    import pandas as pd

    from trustmarl_cli.report.stats import reductions_vs_baseline

    rows = []
    for method, collision in (("rule-based", [10.0, 20.0]), ("trust-sensitive-hv", [5.0, 15.0])):
        for seed, value in enumerate(collision):
            rows.append(dict(method=method, penetration=70.0, density=900.0, seed=seed,
                             collision_rate_pct=value, mean_travel_time_s=100.0, mean_merge_zone_rms_jerk_mps3=0.0,
                             mean_delay_s=10.0))
    rows.append(dict(method="rule-based", penetration=0.0, density=900.0, seed=0,  # 0 % is left out
                     collision_rate_pct=99.0, mean_travel_time_s=1.0, mean_merge_zone_rms_jerk_mps3=1.0,
                     mean_delay_s=1.0))
    table = reductions_vs_baseline(pd.DataFrame(rows), density=900.0)
    row = table.set_index("method").loc["trust-sensitive-hv"]
    assert row["n_pairs"] == 2
    # pairs: 100 (10 - 5) / 10 = 50 and 100 (20 - 15) / 20 = 25
    assert row["collision_rate_pct_reduction_pct"] == pytest.approx(37.5)
    assert row["mean_travel_time_s_reduction_pct"] == pytest.approx(0.0)
    assert math.isnan(row["mean_merge_zone_rms_jerk_mps3_reduction_pct"])  # baseline 0: no ratio
    assert "rule-based" not in set(table["method"])


def test_safety_events_count_totals_and_the_seeds_that_had_one():
    import pandas as pd

    from trustmarl_cli.report.build import safety_events

    episodes = pd.DataFrame({"method": ["human"] * 3 + ["trust-marl"] * 3, "penetration": [70.0] * 6,
                             "density": [2400.0] * 6, "seed": [0, 1, 2] * 2, "n_collisions": [0, 0, 0, 2, 0, 1],
                             "n_teleports": [0, 3, 0, 0, 0, 0], "n_emergency_brakings": [0] * 6})
    summary = safety_events(episodes).set_index("method")
    assert summary.loc["trust-marl", "n_collisions_total"] == 3 and summary.loc["trust-marl", "n_collisions_seeds"] == 2
    assert summary.loc["human", "n_teleports_total"] == 3 and summary.loc["human", "n_teleports_seeds"] == 1
    assert summary.loc["human", "n_seeds"] == 3 and summary.loc["human", "n_emergency_brakings_total"] == 0


def test_the_training_plot_adds_a_panel_of_the_last_curriculum_stage(tmp_path):
    """With stages, a second panel draws the last stage on its own scale (the first stages' low returns would hide
    how the lines end); without, one panel as before."""
    steps = np.arange(0.0, 1000.0, 100.0)
    curves = pd.DataFrame({"algorithm": "masac", "method": "trust-marl", "env_steps": steps,
                           "mean": np.where(steps < 500, -25.0, -1.0), "ci_half_width": 0.5, "n_seeds": 3})
    from trustmarl_cli.report.figures import plot_training

    two = matplotlib.image.imread(plot_training(curves, tmp_path / "two.png", stage_starts={"1": 0.0, "2": 500.0}))
    one = matplotlib.image.imread(plot_training(curves, tmp_path / "one.png"))
    assert two.shape[1] == 1.5 * one.shape[1] and two.shape[0] == one.shape[0]  # 12 in against 8 in wide
    # the right panel's curve spans the zoomed scale: many coloured pixels in its right third
    right = two[:, int(two.shape[1] * 0.75):, :3]
    assert (np.abs(right - right.mean(axis=2, keepdims=True)).max(axis=2) > 0.2).sum() > 200


def test_the_report_counts_the_jobs_per_blas_kernel_from_the_footers(built, tmp_path):
    _, _, report, _, _ = built
    assert "BLAS kernels (a learned method's numbers follow them under `policy_arithmetic: blas`): not recorded (" in report.read_text()

    import json

    from trustmarl_cli.report.load import blas_kernels_of_jobs
    from trustmarl_cli.environment import ENVIRONMENT_KEY

    episode = pa.Table.from_pylist([_row(EPISODES_SCHEMA, {"job_id": "x"})], schema=EPISODES_SCHEMA)
    for job_id, kernel in (("a", "openblas 0.3.31 SkylakeX"), ("b", "openblas 0.3.31 Haswell"),
                           ("c", "openblas 0.3.31 Haswell")):
        data = episode.replace_schema_metadata({ENVIRONMENT_KEY: json.dumps({"blas": [kernel]})})
        _write(tmp_path, "episodes", "trust-marl", 70, 2400, ord(job_id), job_id, data)
    _write(tmp_path, "episodes", "trust-marl", 70, 2400, 9, "d", episode)
    assert blas_kernels_of_jobs([tmp_path], ["a", "b", "c", "d"]) == {
        "not recorded": 1, "openblas 0.3.31 Haswell": 2, "openblas 0.3.31 SkylakeX": 1}
    assert blas_kernels_of_jobs([tmp_path, tmp_path], ["b"]) == {"openblas 0.3.31 Haswell": 1}  # counted once


def test_a_paired_baseline_that_is_not_in_the_results_is_a_one_line_error_and_writes_nothing(built, tmp_path):
    root = built[0]
    out = tmp_path / "report"
    with pytest.raises(ResultsError) as info:
        build_report(root, out, paired_baselines=("human", "marl_gt"))  # a misspelt marl-gt
    message = str(info.value)
    assert message.startswith("--paired-against marl_gt: no such method in these results (") and "\n" not in message
    assert "human" in message  # the methods the results do hold
    assert not out.exists()
