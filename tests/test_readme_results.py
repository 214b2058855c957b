"""The README's result tables are generated from docs/results/ (trustmarl_cli/report/readme.py), so a stale table,
or a CSV cell edited by hand, fails here."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from trustmarl_cli.report import readme

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PUBLISHED = ROOT / "docs" / "results"


def test_every_readme_table_equals_what_its_csvs_generate():
    text = README.read_text()
    blocks = [m["name"] for m in readme.BLOCK.finditer(text)]
    assert set(blocks) == set(readme.RENDERERS), blocks  # every table is in the README, once
    assert readme.stale_blocks(text, PUBLISHED) == []


def test_every_published_experiment_says_where_it_comes_from():
    folders = sorted(p for p in PUBLISHED.iterdir() if p.is_dir())
    assert folders
    for folder in folders:
        source = readme.read_source(folder)
        assert source["experiment"] == folder.name
        assert (ROOT / source["matrix"]).is_file(), source["matrix"]
        assert source["code_version"] and source["commands"]
        assert (folder / "report.md").is_file()


def test_editing_one_csv_cell_makes_its_table_stale(tmp_path):
    copy = tmp_path / "results"
    shutil.copytree(PUBLISHED, copy)
    paired = copy / "learned-900" / "paired_vs_human.csv"
    frame = pd.read_csv(paired)
    row = frame.index[(frame["method"] == "trust-marl") & (frame["metric"] == "mean_travel_time_s")][0]
    frame.loc[row, "method_mean"] += 1.0
    frame.to_csv(paired, index=False)
    assert readme.stale_blocks(README.read_text(), copy) == ["learned-900"]


def _published(folder: Path, *, version: str = "9.9.9") -> Path:
    """A minimal published learned-900 folder: two methods at one penetration."""
    folder.mkdir(parents=True)
    rows = []
    for method, mean in (("rule-based", 316.0), ("trust-marl", 310.0)):
        for metric, value in (("collision_rate_pct", 5.0), ("mean_travel_time_s", mean),
                              ("mean_merge_zone_rms_jerk_mps3", 0.25)):
            rows.append({"method": method, "penetration": 70.0, "density": 900.0, "metric": metric, "n_pairs": 10,
                         "mean_diff": value - 300.0 if metric == "mean_travel_time_s" else 0.0,
                         "ci_half_width": 0.5, "ci_low": 0.0, "ci_high": 0.0,
                         "excludes_zero": metric == "mean_travel_time_s", "method_mean": value,
                         "baseline_mean": 300.0 if metric == "mean_travel_time_s" else value})
    pd.DataFrame(rows).to_csv(folder / "paired_vs_human.csv", index=False)
    pd.DataFrame([{"method": "trust-marl", "penetration": 70.0, "density": 900.0, "n_seeds": 10,
                   "bound_share_mean": 0.61, "shield_share_mean": 0.02}]).to_csv(
        folder / "learned_authority.csv", index=False)
    (folder / "report.md").write_text("# report\n")
    (folder / "source.json").write_text(json.dumps({
        "experiment": folder.name, "matrix": "experiments/learned-900.yaml", "code_version": version,
        "date": "2026-12-23", "commands": ["trustmarl run experiments/learned-900.yaml"]}))
    return folder


def test_the_learned_table_renders_means_paired_differences_and_authority(tmp_path):
    _published(tmp_path / "learned-900")
    text = readme.render_learned_900(tmp_path)
    lines = text.splitlines()
    assert lines[0].startswith("| method | CAV |")
    human, trust = lines[2], lines[3]  # rule-based's rows are in Figure 5's table
    assert human.startswith("| `human` | 70 % | 5.0 | 300.00 |")
    assert "310.00 (**+10.00 ± 0.50**)" in trust and trust.endswith("| 0.61 | 0.020 |")
    assert "`rule-based`" not in text
    assert "9.9.9, `experiments/learned-900.yaml`" in text and "(docs/results/learned-900/report.md)" in text


def test_a_command_line_gives_its_paired_baselines_as_one_comma_list_where_the_first_was():
    assert readme.compact_command("trustmarl report results/x --paired-against human --paired-against rule-based "
                                  "--paired-against marl-gt") == ("trustmarl report results/x "
                                                                  "--paired-against human,rule-based,marl-gt")
    assert readme.compact_command("trustmarl report a --paired-against h b --paired-against r") == \
        "trustmarl report a --paired-against h,r b"
    one = "trustmarl report results/x --paired-against human"
    assert readme.compact_command(one) == one


def test_the_provenance_line_names_the_version_matrix_compact_command_and_report(tmp_path):
    folder = _published(tmp_path / "learned-900")
    source = json.loads((folder / "source.json").read_text())
    source.update(note="`human`: other runs.", commands=["trustmarl run experiments/learned-900.yaml",
                  "trustmarl report results/learned-900 --paired-against human --paired-against marl-gt"])
    (folder / "source.json").write_text(json.dumps(source))
    assert readme.provenance(folder) == (
        "*9.9.9, `experiments/learned-900.yaml`: `trustmarl report results/learned-900 --paired-against "
        "human,marl-gt`. `human`: other runs. [Report](docs/results/learned-900/report.md).*")


def _near_capacity(folder: Path, matrix: str, travel_time: float, teleports: int) -> None:
    """A minimal published learned-2400 folder: `trust-marl` and `game-theory` paired against `human`."""
    folder.mkdir(parents=True)
    rows = [{"method": method, "penetration": 70.0, "density": 2400.0, "metric": metric, "n_pairs": 10,
             "mean_diff": value - base, "ci_half_width": 5.0, "excludes_zero": abs(value - base) > 5.0,
             "method_mean": value, "baseline_mean": base}
            for method in ("trust-marl", "game-theory")
            for metric, value, base in (("mean_travel_time_s", travel_time, 337.3),
                                        ("mainline_throughput_vph", 2350.0, 2392.0))]
    pd.DataFrame(rows).to_csv(folder / "paired_vs_human.csv", index=False)
    pd.DataFrame([{"method": m, "n_collisions_total": 0, "n_teleports_total": n}
                  for m, n in (("human", 0), ("trust-marl", teleports), ("game-theory", 9))]).to_csv(
        folder / "safety_events.csv", index=False)
    _source(folder, matrix)


def test_the_near_capacity_table_gives_human_then_trust_marl_in_its_one_cell(tmp_path):
    _near_capacity(tmp_path / "learned-2400", "experiments/learned-2400.yaml", 337.7, 0)
    table, line = readme.render_learned_2400(tmp_path).split("\n\n")
    lines = table.splitlines()
    assert lines[0] == ("| method (2,400 veh/h, 70 % CAV) | travel time (s) | mainline throughput (veh/h) | "
                        "collisions | teleports |")
    assert lines[2] == "| `human` | 337.3 | 2392 | 0 | 0 |"
    assert lines[3] == "| `trust-marl` | 337.7 (+0.4 ± 5.0) | 2350 (**−42 ± 5**) | 0 | 0 |"
    assert len(lines) == 4  # game-theory's rows stay in the full report
    assert "`experiments/learned-2400.yaml`" in line and "(docs/results/learned-2400/report.md)" in line
    paired = tmp_path / "learned-2400" / "paired_vs_human.csv"
    frame = pd.read_csv(paired)
    pd.concat([frame, frame.assign(penetration=100.0)]).to_csv(paired, index=False)
    with pytest.raises(ValueError, match="shows one cell, found 2"):  # one row per method would mix the cells
        readme.render_learned_2400(tmp_path)


def test_rewrite_fills_only_the_marked_blocks_and_refuses_an_unknown_one(tmp_path):
    _published(tmp_path / "learned-900")
    text = "intro\n<!-- results:learned-900 -->\nold\n<!-- /results -->\noutro\n"
    new = readme.rewrite(text, tmp_path)
    assert new.startswith("intro\n<!-- results:learned-900 -->\n| method |") and new.endswith("<!-- /results -->\noutro\n")
    assert readme.stale_blocks(text, tmp_path) == ["learned-900"] and readme.stale_blocks(new, tmp_path) == []
    with pytest.raises(KeyError, match="results:nonsense"):
        readme.rewrite("<!-- results:nonsense -->\n<!-- /results -->", tmp_path)


def _source(folder: Path, matrix: str) -> None:
    (folder / "report.md").write_text("# report\n")
    (folder / "source.json").write_text(json.dumps({
        "experiment": folder.name, "matrix": matrix, "code_version": "9.9.9", "date": "2026-12-23",
        "commands": [f"trustmarl run {matrix}", f"trustmarl report results/{folder.name}"]}))


def test_the_robustness_table_gives_per_comparison_where_it_helps_hurts_or_makes_no_difference(tmp_path):
    folder = tmp_path / "robustness"
    folder.mkdir()
    rows = []
    for variant, comparison, tt in (("default-mix", "trust-marl − marl-gt", -0.4),
                                    ("default-mix", "trust-sensitive-hv − game-theory", 0.1),
                                    ("deceptive-0.3", "trust-marl − marl-gt", 0.9)):
        for metric, value in (("collision_rate_pct", 0.2), ("mean_travel_time_s", tt),
                              ("mean_merge_zone_rms_jerk_mps3", 0.001)):
            rows.append({"comparison": comparison, "variant": variant, "penetration": 50.0, "density": 1200.0,
                         "metric": metric, "n_pairs": 5, "mean_diff": value, "ci_half_width": 0.3})
    pd.DataFrame(rows).to_csv(folder / "where_trust_matters.csv", index=False)
    pd.DataFrame([{"variant": "deceptive-0.3", "method": "trust-marl-deception", "metric": "collision_rate_pct",
                   "n_pairs": 5, "mean_diff": -2.0, "ci_half_width": 1.5}]).to_csv(
        folder / "paired_vs_trust_marl.csv", index=False)
    pd.DataFrame([{"variant": v, "method": "trust-marl", "pooled_share": s} for v, s in
                  (("default-mix", 0.126), ("deceptive-0.3", 0.093))]).to_csv(folder / "trust_changed_games.csv",
                                                                               index=False)
    _source(folder, "experiments/robustness.yaml")
    parts = readme.render_where_trust_matters(tmp_path).split("\n\n")
    lines = parts[0].splitlines()
    assert lines[0] == "| comparison | helps | hurts | no difference |"
    # per comparison only the (variant, metric) differences whose CI excludes zero, in the matrix's variant order
    assert lines[2] == "| `trust-marl` − `marl-gt` | `default-mix`: travel time −0.40 ± 0.30 s | " \
                       "`deceptive-0.3`: travel time +0.90 ± 0.30 s | 4 of 6 |"
    assert lines[3] == "| `trust-sensitive-hv` − `game-theory` | nowhere | nowhere | 3 of 3 |"
    # the asymmetric update did not run here: no row
    assert lines[4] == "| trained against deception − `trust-marl` | `deceptive-0.3`: conflicts −2.0 ± 1.5 points | " \
                       "nowhere | 0 of 1 |"
    assert len(lines) == 5
    assert "10 paired differences on `default-mix`, `deceptive-0.3` (5 seed pairs each): 2 help, 1 hurt, 7 no difference" in parts[1]
    assert "Trust changed the game's solution in 9.3-12.6 % of the trust-typed games" in parts[1]


def test_the_sensitivity_sentence_gives_each_methods_widest_span_over_the_sweep(tmp_path):
    folder = tmp_path / "trust-sensitivity"
    folder.mkdir()
    rows = [{"base": "default-mix", "method": "trust-marl", "penetration": 70.0, "density": 900.0,
             "alpha_hat": alpha, "tau": tau, "n_seeds": 5,
             **{f"{m}_mean": base + alpha + tau for m, base in (("collision_rate_pct", 5.0), ("mean_travel_time_s", 300.0),
                                                               ("mean_merge_zone_rms_jerk_mps3", 0.2))}}
            for alpha in (0.3, 0.6, 0.9) for tau in (0.3, 0.4, 0.5)]
    partial = [{**row, "method": "trust-sensitive-hv"} for row in rows if row["alpha_hat"] < 0.9 and row["tau"] < 0.5]
    pd.DataFrame(rows + partial).to_csv(folder / "sensitivity.csv", index=False)
    _source(folder, "experiments/trust-sensitivity.yaml")
    lines = readme.render_trust_sensitivity(tmp_path).splitlines()
    # conflicts 5.0 + α̂ + τ: a span of 0.8 points on the full grid, 0.4 on the partial one; the other metrics alike
    assert lines[0] == ("On `default-mix`, conflicts span at most 0.8 points (`trust-marl`) and 0.4 points "
                        "(`trust-sensitive-hv`) over the sweep, travel time 0.80 s and merge-zone jerk 0.800 m/s³ "
                        "(`trust-sensitive-hv` on `default-mix`: 4 of 9 points).")
    assert "`experiments/trust-sensitivity.yaml`" in lines[2]


def test_the_recovery_table_counts_no_drop_and_beyond_horizon_runs_apart_from_the_mean(tmp_path):
    folder = tmp_path / "recovery"
    folder.mkdir()
    rows = [("trust-marl", 900.0, 0, 10, 0, None, None), ("trust-marl", 2400.0, 6, 3, 1, 412.4, 95.2),
            ("rule-based", 900.0, 0, 10, 0, None, None), ("rule-based", 2400.0, 0, 0, 10, None, None)]
    pd.DataFrame([{"variant": None, "method": m, "penetration": 70.0, "density": d, "n_seeds": 10,
                   "n_recovered": rec, "n_no_drop": no, "n_beyond_horizon": beyond, "recovery_mean_s": mean,
                   "recovery_ci_half_width": ci, "recovery_median_s": mean, "recovery_min_s": ci,
                   "recovery_max_s": mean and mean + ci, "per_seed": ""}
                  for m, d, rec, no, beyond, mean, ci in rows]).to_csv(folder / "table4_recovery.csv", index=False)
    _claims(folder, ("recovery", "Section 6.2.5, Table 4", "recovers faster", "410 s vs > 1,000 s", "n/a",
                     "not comparable"))
    _source(folder, "experiments/recovery.yaml")
    lines = readme.render_table4(tmp_path).splitlines()
    assert lines[0] == "| method | 900 veh/h | 2,400 veh/h |"
    assert lines[2] == "| `rule-based` | 10 no drop | 10 > horizon |"  # METHOD_ORDER: rule-based first
    assert lines[3] == "| `trust-marl` | 10 no drop | 412 s (95-508; 6 of 10); 1 > horizon; 3 no drop |"
    assert lines[5] == "| the paper's claim | paper | here | verdict |"
    assert lines[7] == "| recovery (Section 6.2.5) | 410 s vs > 1,000 s | n/a | **not comparable** |"
    assert "`experiments/recovery.yaml`" in lines[9]


def _claims(folder: Path, *rows: tuple[str, ...]) -> None:
    pd.DataFrame([dict(zip(("key", "section", "claim", "paper", "measured", "verdict"), row)) for row in rows]).to_csv(
        folder / "paper_vs_measured.csv", index=False)


def test_the_figure5_table_gives_each_metric_over_the_penetrations_at_900_and_the_papers_verdicts(tmp_path):
    folder = tmp_path / readme.FIGURE5_FOLDER
    folder.mkdir()
    rows = [{"variant": None, "method": method, "penetration": p, "density": d, "n_seeds": 10,
             "collision_rate_pct_mean": base + p / 10, "mean_travel_time_s_mean": 300.0 + d / 100,
             "mean_merge_zone_rms_jerk_mps3_mean": 0.2}
            for method, base in (("trust-marl", 1.0), ("rule-based", 5.0)) for p in (0.0, 100.0) for d in (300.0, 900.0)]
    pd.DataFrame(rows).to_csv(folder / "cells.csv", index=False)
    _claims(folder, ("collisions", "Section 6.2.2, Figure 5 (top row)", "fewer collisions", "2.5 % vs 5.2 %",
                     "1.6 % vs 8.9 %", "supported"), ("recovery", "Section 6.2.5", "x", "y", "z", "n/a"))
    _source(folder, "experiments/paper-short.yaml")
    lines = readme.render_figure5(tmp_path).splitlines()
    assert lines[0] == "| method (0 / 100 % CAV) | unsafe merges (%) | travel time (s) | merge-zone RMS jerk (m/s³) |"
    assert lines[2] == "| `rule-based` | 5.0 / 15.0 | 309.0 / 309.0 | 0.200 / 0.200 |"  # 900 veh/h only
    assert lines[3] == "| `trust-marl` | 1.0 / 11.0 | 309.0 / 309.0 | 0.200 / 0.200 |"
    assert lines[7:9] == ["| collisions (Section 6.2.2) | 2.5 % vs 5.2 % | 1.6 % vs 8.9 % | **supported** |",
                          ""]  # only the Figure 5 claims: no recovery row
    assert "`experiments/paper-short.yaml`" in lines[9]


def test_what_trust_adds_pairs_trust_marl_with_marl_gt_per_penetration_bold_where_the_ci_excludes_zero(tmp_path):
    folder = tmp_path / "learned-900"
    folder.mkdir()
    rows = [{"variant": None, "method": method, "penetration": p, "density": 900.0, "metric": metric, "n_pairs": 10,
             "mean_diff": diff, "ci_half_width": 0.5, "excludes_zero": abs(diff) > 0.5}
            for method in ("trust-marl", "game-theory") for p in (100.0, 70.0)
            for metric, diff in (("collision_rate_pct", 1.4 if p == 100.0 else 0.2), ("mean_travel_time_s", -0.1),
                                 ("mean_merge_zone_rms_jerk_mps3", 0.0), ("mean_delay_s", 9.0))]
    pd.DataFrame(rows).to_csv(folder / "paired_vs_marl_gt.csv", index=False)
    assert readme.what_trust_adds(folder) == (
        "What trust adds, `trust-marl` − `marl-gt` (10 seed pairs, 90 % CI): "
        "70 % CAV: conflicts +0.2 ± 0.5 points, travel time −0.10 ± 0.50 s, jerk +0.000 ± 0.500 m/s³; "
        "100 % CAV: conflicts **+1.4 ± 0.5** points, travel time −0.10 ± 0.50 s, jerk +0.000 ± 0.500 m/s³.")


def test_the_figure4_table_puts_one_shared_training_length_in_its_header_and_several_in_a_column(tmp_path):
    folder = tmp_path / "figure4"
    folder.mkdir()
    _source(folder, "experiments/train/figure4.yaml")

    def lines(steps: dict[str, int]) -> list[str]:
        pd.DataFrame([{"algorithm": algorithm, "method": method, "env_steps": s, "n_seeds": 10, "mean": mean,
                       "ci_half_width": 0.1}
                      for (algorithm, method, mean) in (("masac", "trust-marl", -0.8), ("maddpg", "marl", -1.0))
                      for s in (steps[algorithm] // 2, steps[algorithm])]).to_csv(
            folder / "training_curves.csv", index=False)
        return readme.render_figure4(tmp_path).splitlines()

    same = lines({"masac": 10215, "maddpg": 10215})
    assert same[0] == "| line | seeds | common return after 10,215 decision steps |"
    assert same[2:4] == ["| MASAC + trust | 10 | −0.80 ± 0.10 |", "| MADDPG | 10 | −1.00 ± 0.10 |"]
    several = lines({"masac": 10215, "maddpg": 8000})
    assert several[0] == "| line | seeds | decision steps | common return at the end |"
    assert several[3] == "| MADDPG | 10 | 8000 | −1.00 ± 0.10 |"


def test_the_run_environment_names_the_packages_and_the_cpu_kernels_a_learned_number_depends_on():
    import numpy as np

    environment = readme.run_environment()
    assert environment["packages"]["numpy"] == np.__version__
    assert set(environment["packages"]) == {"numpy", "numba", "torch", "eclipse-sumo", "libsumo"}
    assert environment["blas"] and all(line.split()[0] in ("openblas", "mkl", "blis") for line in environment["blas"])
    assert json.loads(json.dumps(environment)) == environment  # goes into source.json as it is
