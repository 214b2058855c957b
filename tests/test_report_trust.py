"""The report's trust section: a plot when the trust table exists, a note (no crash) when it does not."""

from __future__ import annotations

import matplotlib.image
import pyarrow as pa
from test_report import EPISODES_SCHEMA, _row, _write

from trustmarl_cli.metrics.schema import TRUST_SCHEMA
from trustmarl_cli.report import build_report, load_table
from trustmarl_cli.report.figures import mean_trust

LEVELS = {"cooperative": 0.8, "normal": 0.6, "aggressive": 0.2, "cav": 0.7}


def _results(root, with_trust: bool) -> None:
    for method in ("rule-based", "trust-sensitive-hv"):
        for seed in (0, 1):
            job_id = f"{method}-{seed}"
            episode = pa.Table.from_pylist([_row(EPISODES_SCHEMA, {"job_id": job_id})], schema=EPISODES_SCHEMA)
            _write(root, "episodes", method, 70, 900, seed, job_id, episode)
            if not with_trust:
                continue
            rows = []
            for i in range(5):
                values = {"job_id": job_id, "begin_s": 60.0 * i, "end_s": 60.0 * (i + 1), "n_games": 4,
                          "n_cooperative_games": 3, "n_observations": 10, "cooperative_observation_share": 0.5}
                for group, level in LEVELS.items():
                    values[f"mean_trust_{group}"] = level + 0.01 * seed
                    values[f"n_trust_{group}"] = 2
                rows.append(_row(TRUST_SCHEMA, values))
            _write(root, "trust", method, 70, 900, seed, job_id, pa.Table.from_pylist(rows, schema=TRUST_SCHEMA))


def test_trust_plot_is_embedded_and_shows_the_styles_apart(tmp_path):
    _results(tmp_path / "results", with_trust=True)
    report = build_report(tmp_path / "results", tmp_path / "out")
    text = report.read_text()
    assert "![Trust over time by driving style](trust.png)" in text
    assert "| trust-sensitive-hv | 40 | 75.0 | 100 | 50.0 |" in text
    image = matplotlib.image.imread(tmp_path / "out" / "trust.png")
    assert image.shape[0] > 100 and image.shape[1] > 100
    means = mean_trust(load_table(tmp_path / "results", "trust"))
    pooled = means.groupby("group")["trust"].mean()
    assert pooled["aggressive"] < 0.4 < pooled["cooperative"]
    assert abs(pooled["cooperative"] - 0.805) < 1e-9  # pair-weighted over the two seeds


def test_report_without_trust_table_still_builds(tmp_path):
    _results(tmp_path / "results", with_trust=False)
    text = build_report(tmp_path / "results", tmp_path / "out").read_text()
    assert "No trust data in these results" in text
    assert not (tmp_path / "out" / "trust.png").exists()
