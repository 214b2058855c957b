"""The report on short real runs (issue 9, section 3): sections, numbers, a self-contained HTML, two folders,
training curves and the optional timespace table.

Two tiny matrices run through `trustmarl run` on real SUMO (1.5 km corridor, 3 min window, about 10 s
together): folder A with three methods at 70 % over two densities and the timespace table enabled,
folder B at 100 % without it. The report is built once per module.
"""

from __future__ import annotations

import base64
import math
import shutil
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from trustmarl_cli.cli import app
from trustmarl_cli.metrics.schema import TIMESPACE_SCHEMA
from trustmarl_cli.metrics.timespace import N_LANES, TimespaceGrid, timespace_bin_index
from trustmarl_cli.report import build_report
from trustmarl_cli.report.build import _recovery_section
from trustmarl_cli.report.document import render_markdown
from trustmarl_cli.report.paper import (
    NOT_COMPARABLE,
    NOT_SUPPORTED,
    PAPER_CLAIMS,
    SUPPORTED,
    judge_cell,
    judge_recovery,
)
from trustmarl_cli.report.stats import CI_LEVEL, ci_half_width, recovery_summary

SCENARIO = """\
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 180
  max_drain_s: 120
  detector_period_s: 30
"""
MATRIX_A = """\
name: a
methods: [human, rule-based, trust-sensitive-hv]
penetrations: [70]
densities: [600, 900]
seeds: [0, 1]
""" + SCENARIO + "  timespace: {enabled: true, resolution_s: 2.0, bin_m: 25.0}\n"
MATRIX_B = """\
name: b
methods: [rule-based, trust-sensitive-hv]
penetrations: [100]
densities: [900]
seeds: [0, 1]
""" + SCENARIO
SECTIONS_WITH_DATA = (
    "## Paper vs measured", "## Collision rate, travel time, jerk and delay (Figure 5)",
    "## Reductions relative to the rule-based baseline (Table 3)", "## Paired comparisons against `rule-based`",
    "## Paired comparisons against `human`",
    "## Demand profile (Figure 6)", "## Flow over time (Figure 7)", "## Training reward (Figure 4)",
    "## Capacity curves", "## Time-space diagram of the merge zone", "## Trust over time",
    "## Every cell",
)
FIGURES = ("metrics_grid.png", "demand.png", "flows.png", "training.png", "capacity.png", "timespace.png", "trust.png")


def _training_file(path) -> None:
    """Two algorithms, three seeds logging at different steps, and a column the report must ignore."""
    rows = []
    for algorithm, method, level in (("masac", "trust-marl", 10.0), ("mappo", "mappo", 5.0)):
        for seed in range(3):
            for k in range(30):
                rows.append({"algorithm": algorithm, "method": method, "seed": seed,
                             "stage": "300 veh/h" if k < 15 else "900 veh/h", "env_steps": 1000 * k + 7 * seed,
                             "episode_reward": level + seed, "loss": 0.5})
    pd.DataFrame(rows).to_parquet(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    runner = CliRunner()
    for name, matrix in (("a", MATRIX_A), ("b", MATRIX_B)):
        (root / f"{name}.yaml").write_text(matrix)
        result = runner.invoke(app, ["run", str(root / f"{name}.yaml"), "--out", str(root / name.upper()),
                                     "--jobs", "1"])
        assert result.exit_code == 0, result.output
    _training_file(root / "training_demo.parquet")
    result = runner.invoke(app, ["report", str(root / "A"), str(root / "B"), str(root / "training_demo.parquet"),
                                 "--out", str(root / "report")])
    assert result.exit_code == 0, result.output
    return root


def _episodes(*folders) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(folder / "episodes") for folder in folders], ignore_index=True)


def test_every_section_with_data_is_there(runs):
    text = (runs / "report" / "report.md").read_text()
    for heading in SECTIONS_WITH_DATA:
        assert heading in text, heading
    for figure in FIGURES:
        assert f"]({figure})" in text and (runs / "report" / figure).stat().st_size > 1000, figure
    assert "No episode here has a recovery measurement" in text  # the one section without data: a note
    assert "bands and error bars are 90 % confidence intervals over seeds" in text
    assert "Episodes: 16" in text and "Folders merged: 2" in text
    assert "| Trust-MARL has fewer collisions than rule-based" in text
    assert "**not comparable** | `trust-marl` not in these results |" in text


def test_numbers_agree_with_pandas(runs):
    episodes = _episodes(runs / "A", runs / "B")
    out = runs / "report"
    # Figure 5: one cell mean and its 90 % interval
    cell = episodes[(episodes["method"] == "rule-based") & (episodes["penetration"] == 70)
                    & (episodes["density"] == 900)]
    cells = pd.read_csv(out / "cells.csv")
    row = cells[(cells["method"] == "rule-based") & (cells["penetration"] == 70) & (cells["density"] == 900)].iloc[0]
    assert row["mean_travel_time_s_mean"] == pytest.approx(cell["mean_travel_time_s"].mean())
    assert row["mean_travel_time_s_ci_half_width"] == pytest.approx(ci_half_width(cell["mean_travel_time_s"], 0.90))

    # Table 3: trust-sensitive-hv's travel-time reduction at 900 veh/h, paired by penetration and seed
    high = episodes[episodes["density"] == 900].set_index(["method", "penetration", "seed"])["mean_travel_time_s"]
    base, mine = high.loc["rule-based"], high.loc["trust-sensitive-hv"]
    reduction = (100 * (base - mine) / base).dropna()
    assert len(reduction) == 4  # 70 % and 100 %, two seeds each
    table3 = pd.read_csv(out / "table3_reductions.csv").set_index("method")
    assert table3.loc["trust-sensitive-hv", "mean_travel_time_s_reduction_pct"] == pytest.approx(reduction.mean())
    assert table3.loc["trust-sensitive-hv", "mean_travel_time_s_abs_mean"] == pytest.approx(mine.mean())

    # Paired comparison: delay of trust-sensitive-hv minus rule-based at 70 %, 900 veh/h
    delay = episodes[(episodes["penetration"] == 70) & (episodes["density"] == 900)].set_index(["method", "seed"])
    diff = delay.loc["trust-sensitive-hv", "mean_delay_s"] - delay.loc["rule-based", "mean_delay_s"]
    paired = pd.read_csv(out / "paired_vs_rule_based.csv")
    got = paired[(paired["method"] == "trust-sensitive-hv") & (paired["penetration"] == 70)
                 & (paired["density"] == 900) & (paired["metric"] == "mean_delay_s")].iloc[0]
    assert got["n_pairs"] == 2 and got["mean_diff"] == pytest.approx(diff.mean())
    assert got["ci_half_width"] == pytest.approx(ci_half_width(diff, CI_LEVEL))
    assert bool(got["excludes_zero"]) == (abs(diff.mean()) > got["ci_half_width"])

    # ... and against human (the second default baseline), which folder A holds at 70 %
    vs_human = delay.loc["rule-based", "mean_travel_time_s"] - delay.loc["human", "mean_travel_time_s"]
    paired = pd.read_csv(out / "paired_vs_human.csv")
    got = paired[(paired["method"] == "rule-based") & (paired["penetration"] == 70)
                 & (paired["density"] == 900) & (paired["metric"] == "mean_travel_time_s")].iloc[0]
    assert got["n_pairs"] == 2 and got["mean_diff"] == pytest.approx(vs_human.mean())
    assert "human" not in set(paired["method"])


class _Collector(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def test_html_embeds_every_figure_and_table_and_links_nothing(runs):
    html = (runs / "report" / "report.html").read_text()
    markdown = (runs / "report" / "report.md").read_text()
    parser = _Collector()
    parser.feed(html)
    for tag, attrs in parser.tags:
        for key in ("src", "href", "srcset", "data", "action"):
            value = attrs.get(key)
            if value is not None:
                assert tag == "img" and key == "src" and value.startswith("data:image/png;base64,"), (tag, key)
        assert tag not in ("link", "script", "iframe", "object", "embed"), tag
    images = [attrs["src"] for tag, attrs in parser.tags if tag == "img"]
    assert len(images) == markdown.count("![") == len(FIGURES)
    for uri in images:
        assert base64.b64decode(uri.split(",", 1)[1], validate=True).startswith(b"\x89PNG\r\n\x1a\n")
    assert "http://" not in html and "https://" not in html and "url(" not in html
    assert sum(1 for tag, _ in parser.tags if tag == "table") == markdown.count("\n|---")
    text = " ".join(parser.text)
    for header in ("Collision rate red. (%)", "Mainline throughput (veh/h)",
                   "Cooperative games (%)", "Last common step", "Claim (where)"):
        assert header in text, header


def test_a_job_in_two_folders_counts_once(runs, tmp_path):
    copy = tmp_path / "B2"
    shutil.copytree(runs / "B", copy)
    a_file = next((runs / "A" / "episodes").rglob("*.parquet"))
    job_id = a_file.stem
    for table in ("episodes", "vehicles", "flows", "trust", "timespace"):
        (source,) = (runs / "A" / table).rglob(f"{job_id}.parquet")
        target = copy / source.relative_to(runs / "A")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(source, target)
    text = build_report([runs / "A", copy], tmp_path / "report").read_text()
    assert "Episodes: 16" in text and "jobs found in more than one counted once: 1" in text
    alone = build_report(copy, tmp_path / "b-only").read_text()
    assert "Episodes: 5" in alone


def test_training_curves_follow_the_file(runs):
    curves = pd.read_csv(runs / "report" / "training_curves.csv")
    assert set(curves["algorithm"]) == {"masac", "mappo"} and set(curves["n_seeds"]) == {3}
    masac = curves[curves["algorithm"] == "masac"]
    # constant per seed (10, 11, 12): mean 11, t(0.95, 2) * s / sqrt(3) with s = 1
    assert masac["mean"].to_numpy() == pytest.approx(np.full(len(masac), 11.0))
    assert masac["ci_half_width"].iloc[0] == pytest.approx(2.919986 / math.sqrt(3), rel=1e-5)
    assert masac["env_steps"].min() == 14 and masac["env_steps"].max() == 29_000  # the steps every seed reached


def test_timespace_is_recorded_only_when_asked_and_verify_stays_clean(runs, tmp_path):
    runner = CliRunner()
    for folder in ("A", "B"):
        result = runner.invoke(app, ["verify", str(runs / folder)])
        assert result.exit_code == 0, result.output
    files = sorted((runs / "A" / "timespace").rglob("*.parquet"))
    assert len(files) == 12 and not (runs / "B" / "timespace").exists()
    data = pq.ParquetFile(files[0]).read()  # the file alone, without the hive partition keys
    assert data.schema.equals(TIMESPACE_SCHEMA) and data.num_rows > 100
    frame = data.to_pandas()
    assert frame["mean_speed_mps"].between(0, 40).all() and (frame["n_samples"] > 0).all()
    assert frame["begin_s"].min() >= 60 and frame["end_s"].max() <= 240 and set(frame["lane"]) <= {0, 1, 2}
    text = build_report(runs / "B", tmp_path / "b").read_text()
    assert "No `timespace` table in these results" in text and not (tmp_path / "b" / "timespace.png").exists()

    # Absent by design is sound; absent by accident, or present unrecorded, is damage.
    damaged = tmp_path / "A"
    shutil.copytree(runs / "A", damaged)
    victim = sorted((damaged / "timespace").rglob("*.parquet"))[0]
    victim.unlink()
    result = runner.invoke(app, ["verify", str(damaged)])
    assert result.exit_code == 1 and "missing timespace file" in result.output + result.stderr
    stray = tmp_path / "B"
    shutil.copytree(runs / "B", stray)
    episode = sorted((stray / "episodes").rglob("*.parquet"))[0]
    target = stray / "timespace" / episode.relative_to(stray / "episodes")
    target.parent.mkdir(parents=True)
    pq.write_table(TIMESPACE_SCHEMA.empty_table(), target)
    result = runner.invoke(app, ["verify", str(stray)])
    assert result.exit_code == 1 and "that its episodes file does not record" in result.output + result.stderr


def test_timespace_bins_are_where_the_vehicles_are():
    grid = TimespaceGrid(begin_s=100.0, end_s=200.0, resolution_s=2.0, x0_m=500.0, x1_m=700.0, bin_m=25.0)
    index = timespace_bin_index(grid, 103.0, np.array([499.0, 500.0, 560.0, 699.9, 700.0]), np.array([1, 0, 2, 1, 1]))
    n_x = 8
    assert index.tolist() == [-1, (1 * n_x + 0) * N_LANES + 0, (1 * n_x + 2) * N_LANES + 2,
                              (1 * n_x + 7) * N_LANES + 1, -1]
    assert (timespace_bin_index(grid, 200.0, np.array([600.0]), np.array([1])) == -1).all()  # after the window


def _claim(key):
    return next(c for c in PAPER_CLAIMS if c.key == key)


def test_cell_verdicts_follow_the_paired_interval():
    rows = [{"method": m, "penetration": 100.0, "density": 900.0, "seed": s, "collision_rate_pct": v + s * 0.1}
            for m, v in (("rule-based", 5.0), ("trust-marl", 2.5)) for s in range(3)]
    episodes = pd.DataFrame(rows)
    assert judge_cell(_claim("collisions"), episodes).verdict == SUPPORTED
    worse = episodes.assign(collision_rate_pct=np.where(episodes["method"] == "trust-marl", 6.0, 5.0)
                            + episodes["seed"] * 0.1)
    assert judge_cell(_claim("collisions"), worse).verdict == NOT_SUPPORTED
    verdict = judge_cell(_claim("collisions"), episodes[episodes["method"] == "rule-based"])
    assert verdict.verdict == NOT_COMPARABLE and "`trust-marl`" in verdict.why


def test_recovery_shows_words_not_numbers_for_no_drop_and_beyond_horizon(tmp_path):
    statuses = {"rule-based": ["> horizon", "> horizon", "recovered"], "trust-marl": ["recovered", "no drop", "recovered"]}
    times = {"rule-based": [np.nan, np.nan, 900.0], "trust-marl": [400.0, np.nan, 420.0]}
    rows = [{"method": m, "penetration": 70.0, "density": 900.0, "seed": s, "recovery_status": statuses[m][s],
             "recovery_time_s": times[m][s]} for m in statuses for s in range(3)]
    rows.append({"method": "human", "penetration": 70.0, "density": 900.0, "seed": 0, "recovery_status": None,
                 "recovery_time_s": np.nan})
    episodes = pd.DataFrame(rows)
    summary = recovery_summary(episodes).set_index("method")
    assert "human" not in summary.index  # no measurement: not a row
    assert summary.loc["rule-based", "per_seed"] == "seed 0: > horizon, seed 1: > horizon, seed 2: 900 s"
    assert summary.loc["trust-marl", "per_seed"] == "seed 0: 400 s, seed 1: no drop, seed 2: 420 s"
    assert summary.loc["trust-marl", "recovery_mean_s"] == pytest.approx(410.0)
    assert summary.loc["trust-marl", ["recovery_min_s", "recovery_max_s"]].tolist() == [400.0, 420.0]  # recovered only
    text = render_markdown(_recovery_section(episodes, CI_LEVEL, tmp_path))
    assert "| rule-based | 70 | 900 | 3 | 900 ± n/a (median 900) | 1 / 2 / 0 |" in text
    verdict = judge_recovery(_claim("recovery"), episodes)
    assert verdict.verdict == SUPPORTED and "rule-based median > horizon" in verdict.measured
    no_columns = judge_recovery(_claim("recovery"), episodes.drop(columns=["recovery_status"]))
    assert no_columns.verdict == NOT_COMPARABLE



def test_bottleneck_claim_compares_with_the_next_best_method_in_the_first_90_minutes():
    from trustmarl_cli.report.paper import bottleneck_gain, judge_bottleneck

    rows = [{"method": m, "penetration": 70.0, "density": 900.0, "seed": s, "group": "bottleneck",
             "begin_s": 600.0 * i, "end_s": 600.0 * (i + 1), "flow_vph": (f if i < 9 else 0.0) + 10 * s}
            for m, f in (("trust-marl", 1150.0), ("rule-based", 1000.0), ("human", 900.0))
            for s in range(3) for i in range(12)]  # the last intervals (after 90 min) must not count
    flows = pd.DataFrame(rows)
    gain = bottleneck_gain(flows, (900.0, 70.0)).set_index("method")
    expected = np.mean([100 * 150 / (1000 + 10 * s) for s in range(3)])
    assert gain.loc["trust-marl", "versus"] == "rule-based"
    assert gain.loc["trust-marl", "gain_pct"] == pytest.approx(expected)
    assert judge_bottleneck(_claim("bottleneck_flow"), flows, (900.0, 70.0)).verdict == SUPPORTED
    assert judge_bottleneck(_claim("bottleneck_flow"), flows[flows["method"] != "trust-marl"],
                            (900.0, 70.0)).verdict == NOT_COMPARABLE
