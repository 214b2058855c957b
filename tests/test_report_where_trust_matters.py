"""The report's 'Where trust matters' (issue 29, item 7; docs/decisions/where_trust_matters.md): paired differences
of the methods with trust against those without, per variant, with a verdict; the two trust updates against each
other where the results hold both; trust around a deceptive driver's switch; and the metrics against α̂ and τ.

Synthetic results folders with hand-made values, plus one real run of a two-update matrix on the test corridor."""

from __future__ import annotations

import json
import re

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from test_report import _row
from typer.testing import CliRunner

from trustmarl_cli.cli import app
from trustmarl_cli.metrics.schema import EPISODES_SCHEMA, TRUST_SINCE_SWITCH_SCHEMA
from trustmarl_cli.report import build_report, load_table
from trustmarl_cli.report.stats import (
    HELPS,
    HURTS,
    NO_DIFFERENCE,
    TOO_FEW_PAIRS,
    ci_half_width,
    paired_between,
    sensitivity_cells,
    sweep_base,
    trust_settings,
    verdict,
    where_trust_matters,
)
from trustmarl_cli.run import executor
from trustmarl_cli.run.verify import verify_folder

SEEDS = (0, 1, 2, 3)
CONFLICTS, TRAVEL, JERK = "collision_rate_pct", "mean_travel_time_s", "mean_merge_zone_rms_jerk_mps3"
EQ17 = {"alpha_hat": 0.6, "tau": 0.4}
ROBUST = {**EQ17, "update": "asymmetric", "asymmetric": {"alpha_up": 0.3, "alpha_down": 0.9}}
HEAVY = {"styles": {"aggressive": {"share": 0.6}}}  # another driver mix: a scenario of its own


def _scenario(trust: dict, drivers: dict | None = None) -> dict:
    return {"warmup_s": 60, "trust": trust, "drivers": drivers or {"styles": {"aggressive": {"share": 0.2}}}}


def _write(root, table: str, variant: str, method: str, penetration, density, seed: int, job_id: str,
           data: pa.Table) -> None:
    folder = (root / table / f"variant={variant}" / f"method={method}" / f"penetration={penetration:g}"
              / f"density={density:g}" / f"seed={seed}")
    folder.mkdir(parents=True, exist_ok=True)
    pq.write_table(data, folder / f"{job_id}.parquet")


def _episode(root, variant: str, method: str, seed: int, scenario: dict | None, values: dict, *,
             penetration=50, density=1200, controller: str | None = None, policy: dict | None = None) -> str:
    """One episode file, and its `_jobs/` spec unless `scenario` is None; `controller`: a matrix alias's method."""
    job_id = f"{variant}-{method}-{penetration}-{seed}"
    row = _row(EPISODES_SCHEMA, {"job_id": job_id, **values})
    _write(root, "episodes", variant, method, penetration, density, seed, job_id,
           pa.Table.from_pylist([row], schema=EPISODES_SCHEMA))
    if scenario is not None:
        (root / "_jobs").mkdir(exist_ok=True)
        spec = {"method": method, "controller": controller, "policy": policy, "scenario": scenario}
        (root / "_jobs" / f"{job_id}.json").write_text(json.dumps(spec))
    return job_id


# Per seed: trust-marl has 2 points fewer conflicts than marl-gt (helps), trust-sensitive-hv 3 more than
# game-theory (hurts); travel times differ by +-0.5 s alternately (no difference); jerk is the same (no difference).
NOISE = {0: 0.3, 1: -0.2, 2: 0.1, 3: -0.4}
TRAVEL_SWING = {0: 0.5, 1: -0.5, 2: 0.5, 3: -0.5}


def _values(method: str, seed: int, robust: bool = False) -> dict:
    conflicts = 10.0 + seed + {"trust-marl": -2.0 + NOISE[seed], "trust-sensitive-hv": 3.0 + NOISE[seed]}.get(method, 0)
    if robust and method == "trust-marl":
        conflicts -= 1.0 + 0.1 * seed  # the asymmetric update: about one point fewer than trust-marl under Eq 17
    travel = 100.0 + seed + (TRAVEL_SWING[seed] if method in ("trust-marl", "trust-sensitive-hv") else 0.0)
    return {CONFLICTS: conflicts, TRAVEL: travel, JERK: 1.0 + 0.01 * seed}


METHODS = ("marl-gt", "trust-marl", "game-theory", "trust-sensitive-hv")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Variants `eq17` and `robust` (the same scenario but for trust.update), `heavy` (another mix, asymmetric);
    a 70 % cell with one seed only."""
    root = tmp_path_factory.mktemp("study") / "results"
    for variant, trust, drivers in (("eq17", EQ17, None), ("robust", ROBUST, None), ("heavy", ROBUST, HEAVY)):
        for method in METHODS:
            for seed in SEEDS:
                _episode(root, variant, method, seed, _scenario(trust, drivers),
                         _values(method, seed, robust=variant != "eq17"))
            _episode(root, variant, method, 0, _scenario(trust, drivers), _values(method, 0), penetration=70)
    return root


def test_the_verdict_is_the_side_of_zero_the_whole_ci_lies_on():
    assert verdict(-1.0, 0.5) == HELPS and verdict(1.0, 0.5) == HURTS
    assert verdict(-1.0, 1.0) == NO_DIFFERENCE and verdict(0.4, 1.0) == NO_DIFFERENCE  # a CI touching 0 holds it
    assert verdict(0.0, 0.0) == NO_DIFFERENCE and verdict(-2.0, float("nan")) == TOO_FEW_PAIRS


def test_paired_between_pairs_seeds_across_variants():
    episodes = pd.DataFrame([
        {"variant": v, "method": "m", "penetration": 50.0, "density": 900.0, "seed": s, CONFLICTS: x}
        for v, values in (("a", [5.0, 7.0, 9.0]), ("b", [4.0, 5.0, 9.0])) for s, x in enumerate(values)
    ] + [{"variant": "a", "method": "other", "penetration": 50.0, "density": 900.0, "seed": 0, CONFLICTS: 0.0}])
    diffs = paired_between(episodes, ("b", "m"), ("a", "m"), metrics=[CONFLICTS])
    row = diffs.iloc[0]
    assert len(diffs) == 1 and (row.variant, row.method, row.baseline_variant, row.baseline) == ("b", "m", "a", "m")
    assert row.n_pairs == 3 and row.mean_diff == pytest.approx(-1.0)  # (-1, -2, 0) / 3
    assert row.ci_half_width == pytest.approx(ci_half_width([-1.0, -2.0, 0.0]))


def test_trust_contrasts_per_variant_and_the_update_contrast_only_between_matching_scenarios(study):
    episodes, settings = _episodes_and_settings(study)
    diffs = where_trust_matters(episodes, settings)
    at50 = diffs[diffs["penetration"] == 50]
    verdicts = {(r.comparison, r.variant, r.baseline_variant, r.metric): r.verdict for r in at50.itertuples()}
    for variant in ("eq17", "robust", "heavy"):
        assert verdicts["trust-marl − marl-gt", variant, variant, CONFLICTS] == "trust helps"
        assert verdicts["trust-sensitive-hv − game-theory", variant, variant, CONFLICTS] == "trust hurts"
        assert verdicts["trust-marl − marl-gt", variant, variant, TRAVEL] == "no difference"
        assert verdicts["trust-marl − marl-gt", variant, variant, JERK] == "no difference"
    # robust is eq17 but for the update; heavy is another driver mix, so it is never paired with eq17
    updates = at50[at50["treatment"] == "asymmetric update"]
    assert set(zip(updates["variant"], updates["baseline_variant"])) == {("robust", "eq17")}
    assert set(updates["method"]) == set(METHODS)
    assert verdicts["trust-marl: asymmetric − ewma", "robust", "eq17", CONFLICTS] == "asymmetric update helps"
    assert verdicts["marl-gt: asymmetric − ewma", "robust", "eq17", CONFLICTS] == "no difference"
    row = at50[(at50["comparison"] == "trust-marl: asymmetric − ewma") & (at50["metric"] == CONFLICTS)].iloc[0]
    assert row.mean_diff == pytest.approx(-1.15) and row.n_pairs == 4  # -(1 + 0.1 s) over seeds 0-3
    assert (diffs.loc[diffs["penetration"] == 70, "verdict"] == "too few pairs").all()  # one seed: no interval
    # without the specs there is no update contrast, the trust contrasts stay
    assert set(where_trust_matters(episodes)["treatment"]) == {"trust"}


def test_a_matrix_alias_is_paired_with_its_twin_and_with_its_method_under_the_other_update(tmp_path):
    """robustness.yaml's rows: `trust-marl-robust` (trust-marl's policy, the asymmetric update) and
    `trust-marl-deception` (another checkpoint, Eq 17) beside `trust-marl` and `marl-gt` in one variant."""
    root = tmp_path / "results"
    shipped, trained = {"path": "p.pt", "sha256": "a" * 64}, {"path": "q.pt", "sha256": "b" * 64}
    rows = (("marl-gt", None, EQ17, {"path": "m.pt", "sha256": "c" * 64}), ("trust-marl", None, EQ17, shipped),
            ("trust-marl-robust", "trust-marl", ROBUST, shipped), ("trust-marl-deception", "trust-marl", EQ17, trained))
    for method, controller, trust, policy in rows:
        for seed in SEEDS:
            values = _values("trust-marl" if controller else method, seed, robust=method == "trust-marl-robust")
            _episode(root, "deceptive-0.3", method, seed, _scenario(trust), values, controller=controller,
                     policy=policy)
    diffs = where_trust_matters(*_episodes_and_settings(root))
    assert set(diffs["comparison"]) == {"trust-marl − marl-gt", "trust-marl-robust − marl-gt",
                                        "trust-marl-deception − marl-gt",
                                        "trust-marl-robust − trust-marl: asymmetric − ewma"}
    row = diffs[(diffs["comparison"] == "trust-marl-robust − trust-marl: asymmetric − ewma")
                & (diffs["metric"] == CONFLICTS)].iloc[0]
    assert (row.variant, row.baseline_variant, row.method, row.baseline) == (
        "deceptive-0.3", "deceptive-0.3", "trust-marl-robust", "trust-marl")
    assert row.mean_diff == pytest.approx(-1.15) and row.verdict == "asymmetric update helps"


def _episodes_and_settings(root) -> tuple[pd.DataFrame, pd.DataFrame]:
    specs = {path.stem: json.loads(path.read_text()) for path in (root / "_jobs").glob("*.json")}
    return load_table(root, "episodes"), trust_settings(specs)


def test_the_report_shows_the_differences_the_verdict_lines_and_the_csv(study, tmp_path):
    text = build_report(study, tmp_path).read_text()
    assert "## Where trust matters" in text
    table = pd.read_csv(tmp_path / "where_trust_matters.csv", keep_default_na=False)
    assert set(table["comparison"]) == {"trust-marl − marl-gt", "trust-sensitive-hv − game-theory",
                                        *(f"{m}: asymmetric − ewma" for m in METHODS)}
    assert re.search(r"\| `eq17` \| trust-marl − marl-gt \| 50 \| 1200 \| 4 \| \*\*-2\.050 ± [0-9.]+\*\* \|", text)
    assert ("- `eq17`, 50 % CAV, 1200 veh/h, trust-sensitive-hv − game-theory: conflicts: trust hurts; "
            "travel time: no difference; merge-zone jerk: no difference") in text
    assert ("- `robust` vs `eq17`, 50 % CAV, 1200 veh/h, trust-marl: asymmetric − ewma: conflicts: asymmetric "
            "update helps;") in text
    assert "`eq17`, 70 % CAV, 1200 veh/h, trust-marl − marl-gt: conflicts: too few pairs" in text
    # no deceptive drivers and no α̂ or τ sweep here: both say so
    assert "No `trust_since_switch` table in these results" in text
    assert "No method here was run at two or more (α̂, τ) points" in text


def test_results_without_the_methods_or_the_specs_say_there_is_nothing_to_pair(tmp_path):
    root = tmp_path / "results"
    for seed in SEEDS[:2]:
        _episode(root, "only", "rule-based", seed, None, _values("rule-based", seed))
    text = build_report(root, tmp_path / "out").read_text()
    assert "no readable `_jobs/<job_id>.json`" in text and "so there is nothing to pair" in text
    assert not (tmp_path / "out" / "where_trust_matters.csv").exists()


def test_sweep_base_drops_the_alpha_and_tau_parts_of_a_label():
    assert sweep_base("deceptive,alpha_hat=0.3,tau=0.4") == "deceptive"
    assert sweep_base("alpha_hat=0.3,tau=0.4") == "" and sweep_base("heavy") == "heavy"
    assert sweep_base("trust.alpha_hat=0.9,mix") == "mix"


def test_sensitivity_reads_alpha_and_tau_from_the_specs_and_draws_each_metric_against_them(tmp_path):
    root = tmp_path / "results"
    for mix in ("default", "deceptive"):
        for alpha in (0.3, 0.6, 0.9):
            for tau in (0.3, 0.5):
                variant = f"{mix},alpha_hat={alpha:g},tau={tau:g}"
                for seed in SEEDS[:3]:
                    values = {CONFLICTS: 10 * alpha + tau + seed + (5.0 if mix == "deceptive" else 0.0),
                              TRAVEL: 100.0 + seed, JERK: 1.0}
                    _episode(root, variant, "trust-marl", seed, _scenario({"alpha_hat": alpha, "tau": tau},
                                                                          {"mix": mix}), values)
    cells = sensitivity_cells(*_episodes_and_settings(root))
    assert len(cells) == 2 * 3 * 2 and set(cells["base"]) == {"default", "deceptive"}
    point = cells[(cells["base"] == "deceptive") & (cells["alpha_hat"] == 0.9) & (cells["tau"] == 0.5)].iloc[0]
    assert point[f"{CONFLICTS}_mean"] == pytest.approx(9.0 + 0.5 + 1.0 + 5.0) and point["n_seeds"] == 3
    text = build_report(root, tmp_path / "out").read_text()
    assert "### Sensitivity to α̂ and τ" in text and (tmp_path / "out" / "sensitivity.png").stat().st_size > 10_000
    csv = pd.read_csv(tmp_path / "out" / "sensitivity.csv")
    assert len(csv) == 12 and sorted(csv["alpha_hat"].unique()) == [0.3, 0.6, 0.9]


def test_the_trajectory_figure_pools_the_table_per_variant_and_update(tmp_path):
    root = tmp_path / "results"
    for variant, trust, level in (("eq17", EQ17, 0.4), ("robust", ROBUST, 0.1)):
        for seed in (0, 1):
            job_id = _episode(root, variant, "trust-sensitive-hv", seed, _scenario(trust), _values("x", seed))
            rows = [_row(TRUST_SINCE_SWITCH_SCHEMA, {
                "job_id": job_id, "since_switch_begin_s": b, "since_switch_end_s": b + 5.0,
                "mean_trust": 0.9 if b < 0 else level + 0.1 * seed, "n_observations": 2 + seed, "n_drivers": 1})
                for b in (-10.0, -5.0, 0.0, 5.0)]
            _write(root, "trust_since_switch", variant, "trust-sensitive-hv", 50, 1200, seed, job_id,
                   pa.Table.from_pylist(rows, schema=TRUST_SINCE_SWITCH_SCHEMA))
    text = build_report(root, tmp_path / "out").read_text()
    assert "### Trust towards deceptive drivers around their switch" in text
    assert (tmp_path / "out" / "trust_since_switch.png").stat().st_size > 10_000
    curves = pd.read_csv(tmp_path / "out" / "trust_since_switch.csv")
    first_after = curves[(curves["since_switch_begin_s"] == 0.0) & (curves["variant"] == "robust")].iloc[0]
    assert first_after.trust_update == "asymmetric" and first_after.n_observations == 5 and first_after.n_jobs == 2
    assert first_after.mean_trust == pytest.approx((2 * 0.1 + 3 * 0.2) / 5)
    # kept share: after (0.1 x 2 + 0.2 x 3) / 5 = 0.16 of 0.9 before, against (0.4 x 2 + 0.5 x 3) / 5 = 0.46
    assert "| `robust` | asymmetric | trust-sensitive-hv | 0.900 | 10 | 0.160 | 10 | 0.178 |" in text
    assert "| `eq17` | ewma | trust-sensitive-hv | 0.900 | 10 | 0.460 | 10 | 0.511 |" in text


# ------------------------------------------------------------------------------------------------ a real run
TWO_UPDATES = """
name: where-trust-matters
methods: [game-theory, trust-sensitive-hv]
penetrations: [50]
densities: [1200]
seeds: [0, 1]
scenario:
  warmup_s: 30
  duration_s: 150
  max_drain_s: 150
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  drivers:
    styles:
      cooperative: {share: 0.3, desired_speed_mps: [28.5, 1.5], time_headway_s: [1.5, 0.1],
                    max_accel_mps2: [0.9, 0.1], politeness: [0.5, 0.1], yield_from_m: 10.0, closes_gaps: false}
      normal: {share: 0.2, desired_speed_mps: [30.0, 1.5], time_headway_s: [1.2, 0.1], max_accel_mps2: [1.0, 0.1],
               politeness: [0.2, 0.05], yield_from_m: -10.0, closes_gaps: false}
      aggressive: {share: 0.2, desired_speed_mps: [31.5, 1.5], time_headway_s: [0.9, 0.1],
                   max_accel_mps2: [1.4, 0.15], politeness: [0.0, 0.02], yield_from_m: null, closes_gaps: true}
      deceptive: {share: 0.3, desired_speed_mps: [28.5, 1.5], time_headway_s: [1.5, 0.1],
                  max_accel_mps2: [0.9, 0.1], politeness: [0.5, 0.1], yield_from_m: 10.0, closes_gaps: false}
sweep:
  trust.update: [ewma, asymmetric]
"""


def test_a_two_update_matrix_runs_verifies_and_reports_where_trust_matters(tmp_path, monkeypatch):
    """Real SUMO on the 1.5 km test corridor: 8 short episodes with deceptive drivers, Eq 17 and the robust update."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(executor.EPISODE_FN_ENV, raising=False)
    (tmp_path / "m.yaml").write_text(TWO_UPDATES)
    result = CliRunner().invoke(app, ["run", "m.yaml", "--out", "out", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    out = tmp_path / "out"
    files = sorted((out / "trust_since_switch").rglob("*.parquet"))
    assert len(files) == 8 and sorted(p.name for p in (out / "trust_since_switch").iterdir()) == [
        "variant=update%3Dasymmetric", "variant=update%3Dewma"]  # "=" encoded: duckdb reads it (sweeps.md)
    assert verify_folder(out).problems == ()
    report = CliRunner().invoke(app, ["report", "out"])
    assert report.exit_code == 0, report.output
    table = pd.read_csv(out / "report" / "where_trust_matters.csv", keep_default_na=False)
    assert set(table["comparison"]) == {"trust-sensitive-hv − game-theory", "game-theory: asymmetric − ewma",
                                        "trust-sensitive-hv: asymmetric − ewma"}
    assert set(table["verdict"]) <= {"trust helps", "trust hurts", "no difference", "asymmetric update helps",
                                     "asymmetric update hurts"}
    assert (table["n_pairs"] == 2).all()
    # game-theory never reads trust: under either update it drives the same traffic, seed by seed
    unchanged = table[table["comparison"] == "game-theory: asymmetric − ewma"]
    assert len(unchanged) == 3 and (unchanged["mean_diff"] == 0).all() and set(unchanged["verdict"]) == {
        "no difference"}
    curves = pd.read_csv(out / "report" / "trust_since_switch.csv")
    assert set(curves["trust_update"]) == {"ewma", "asymmetric"}
    assert (out / "report" / "trust_since_switch.png").is_file()
    # a trust_since_switch file its episodes footer records is required: removing one is a problem
    files[0].unlink()
    assert any("missing trust_since_switch file" in p.detail for p in verify_folder(out).problems)
