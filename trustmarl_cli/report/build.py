"""Build `report.md`, a self-contained `report.html`, their PNG figures and the CSV tables from results folders.

The report is read-only towards the results: it reads `RESULTS/<table>/...` of
every folder given (merged; a job found twice counts once, by job_id), counts
`RESULTS/_failures/*.json`, and writes only inside `out_dir`. It is meant to be
run while a matrix is still running, after parts of it failed, or on any subset
of the experiments: each section is shown when its data is there and replaced
by a one-line note when not. Only folders without a single readable episode are
an error (`ResultsError`), since then there is nothing to report.

The sections (paper Sections 5-6): paper vs measured, Figure 5 (the grid),
Table 3 (reductions and absolute values), paired comparisons against
rule-based, Table 4 (recovery), Figures 6-7 (demand and flows), Figure 4
(training), capacity curves, a time-space diagram, trust, where trust matters (issue 29:
trust's paired differences and verdicts, trust around a deceptive driver's switch, α̂ × τ), and every cell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from trustmarl_cli.errors import OutputError, ResultsError
from trustmarl_cli.report import paper
from trustmarl_cli.report.document import Block, Bullets, Heading, Image, Para, render_html, render_markdown, table
from trustmarl_cli.report.figures import (
    FLOW_GROUPS,
    SHARED_ZERO_LABEL,
    TRUST_SMOOTHING,
    mean_trust,
    method_colors,
    plot_capacity,
    plot_demand,
    plot_flows,
    plot_metric_grid,
    plot_sensitivity,
    plot_timespace,
    plot_training,
    plot_trust,
    plot_trust_since_switch,
)
from trustmarl_cli.report.load import (
    Results,
    blas_kernels_of_jobs,
    job_geometry,
    job_specs,
    load_results,
    load_training,
    training_files,
)
from trustmarl_cli.report.stats import (
    BASELINE_METHOD,
    COMMON_RETURN,
    CAPACITY_METRICS,
    CI_LEVEL,
    JERK_READING,
    METRICS,
    NO_VARIANT,
    PAIRED_METRICS,
    RECOVERY_STATUS,
    CELL_KEYS,
    SWITCH_WINDOW_S,
    TRUST_CONTRASTS,
    TRUST_STUDY_METRICS,
    VARIANT,
    ci_half_width,
    complete_cells,
    has_variants,
    paired_differences,
    pooled_zero_penetration,
    recovery_summary,
    reduction_table,
    sensitivity_cells,
    summarize_cells,
    switch_fall,
    training_curves,
    training_reward_column,
    trust_settings,
    trust_since_switch_curves,
    where_trust_matters,
    with_conflict_rate,
    with_variant,
    zero_penetration_differs,
)

REPORT_MD = "report.md"
REPORT_HTML = "report.html"
CELLS_CSV = "cells.csv"
TABLE3_CSV = "table3_reductions.csv"
PAIRED_BASELINES = (BASELINE_METHOD, "human")
"""Baselines of the paired comparisons: the paper's (Table 3) and the all-human reference at the same seeds."""


def method_list(values: Sequence[str] | None) -> tuple[str, ...]:
    """`--paired-against a,b --paired-against c` as ("a", "b", "c"): comma lists and repeats, in order, once each."""
    names = (name.strip() for value in values or () for name in value.split(","))
    return tuple(dict.fromkeys(name for name in names if name))


def paired_csv_name(baseline: str) -> str:
    """`paired_vs_rule_based.csv` for `rule-based`, and so on."""
    return "paired_vs_" + "".join(c if c.isalnum() else "_" for c in baseline) + ".csv"
RECOVERY_CSV = "table4_recovery.csv"
CAPACITY_CSV = "capacity.csv"
AUTHORITY_CSV = "learned_authority.csv"
SAFETY_CSV = "safety_events.csv"
TRAINING_CSV = "training_curves.csv"
PAPER_CSV = "paper_vs_measured.csv"
GRID_PNG = "metrics_grid.png"
FLOWS_PNG = "flows.png"
DEMAND_PNG = "demand.png"
TRUST_PNG = "trust.png"
TRAINING_PNG = "training.png"
CAPACITY_PNG = "capacity.png"
TIMESPACE_PNG = "timespace.png"


def build_report(
    results_dir: Path | Sequence[Path],
    out_dir: Path,
    *,
    flow_density: float | None = None,
    flow_penetration: float | None = None,
    level: float = CI_LEVEL,
    training: Sequence[Path] = (),
    paired_baselines: Sequence[str] | None = None,
) -> Path:
    """Write the report of one or more results folders into `out_dir` and return the path of `report.md`.

    `training` adds training-curve Parquet files to those found under each folder's `training/`.
    The flow figure shows `flow_density` (default: the highest density with flow data) at
    `flow_penetration` (default: the highest penetration with flow data at that density).
    `paired_baselines`: one paired-comparison section against each of these methods; each must be a method of the
    results (a ResultsError names the first that is not, before anything is written). None: `PAIRED_BASELINES`,
    `rule-based` always (saying so when it is missing) and `human` where the results hold it. Skipped files are
    listed in the report.
    """
    dirs = [Path(results_dir)] if isinstance(results_dir, (str, Path)) else [Path(d) for d in results_dir]
    out_dir = Path(out_dir)
    warnings: list[str] = []
    results = load_results(dirs, warnings_out=warnings)
    train = load_training(training_files([*dirs, *map(Path, training)], warnings_out=warnings), warnings_out=warnings)
    episodes = with_variant(with_conflict_rate(results.episodes))
    flows, trust, timespace = (None if results.tables[name] is None else with_variant(results.tables[name])
                               for name in ("flows", "trust", "timespace"))
    methods = sorted(episodes["method"].unique())
    if paired_baselines is None:
        paired_baselines = PAIRED_BASELINES
    elif absent := [b for b in paired_baselines if b not in methods]:
        raise ResultsError(f"--paired-against {absent[0]}: no such method in these results "
                           f"({', '.join(methods)})")
    penetrations = sorted(episodes["penetration"].unique())
    densities = sorted(episodes["density"].unique())
    variants = sorted(episodes[VARIANT].unique())
    cells = complete_cells(summarize_cells(episodes, level=level), methods, penetrations, densities, variants)
    cells = cells.sort_values([VARIANT, "density", "penetration", "method"], ignore_index=True)
    differs = zero_penetration_differs(episodes)
    shared = pooled_zero_penetration(episodes, level=level) if 0.0 in penetrations and not differs else None
    flow_methods = [] if flows is None else list(flows["method"].unique())
    colors = method_colors(sorted(set(methods) | set(flow_methods)))
    # The demand, flow and time-space figures draw one scenario: the first variant's (the tables hold them all).
    flows_shown, timespace_shown = (_of_variant(frame, variants[0]) for frame in (flows, timespace))
    flow_cell = _choose_flow_cell(flows_shown, flow_density, flow_penetration)

    _make_dir(out_dir)
    plot_metric_grid(cells, out_dir / GRID_PNG, shared_zero=shared, colors=colors, level=level)
    cells.to_csv(out_dir / CELLS_CSV, index=False)
    duplicates = int(episodes.duplicated([VARIANT, "method", "penetration", "density", "seed"]).sum())
    if duplicates:
        warnings.append(
            f"{duplicates} episode(s) repeat a (variant, method, penetration, density, seed) of another job id; "
            "they are averaged per seed, so each seed counts once"
        )
    verdicts = paper.judge_all(episodes, flows, flow_cell, level)
    pd.DataFrame([{"key": v.claim.key, "section": v.claim.section, "claim": v.claim.claim, "paper": v.claim.paper,
                   "measured": v.measured, "verdict": v.verdict, "why": v.why} for v in verdicts]
                 ).to_csv(out_dir / PAPER_CSV, index=False)

    blocks: list[Block] = [
        Heading("Trust-MARL on-ramp merging: results report", 1),
        Para("Sources: " + ", ".join(f"`{d}`" for d in dirs)),
        *_coverage(results, episodes, cells, methods, penetrations, densities),
        *_warnings_section(warnings),
        *_paper_section(verdicts, level),
        Heading("Collision rate, travel time, jerk and delay (Figure 5)"),
        Image("Metrics by penetration, one column per density", GRID_PNG),
        Para(f"Lines are means over seeds; bands and error bars are {level * 100:g} % confidence intervals over "
             "seeds (Student t; the seed counts are in the table of every cell below)."),
        Para(f"Jerk row: {JERK_READING} (the reading closest to the paper's, docs/decisions/report.md). "
             "Delay row: travel time minus the free-flow time at the vehicle's own desired speed "
             "(docs/metrics.md)."),
        Para(_zero_note(penetrations, differs)),
        *_reduction_section(episodes, densities, level, out_dir),
        # The paper's baseline always gets its section (saying so when it is missing); others only when present.
        *(block for baseline in paired_baselines if baseline == BASELINE_METHOD or baseline in methods
          for block in _paired_section(episodes, baseline, level, out_dir)),
        *_trust_changed_section(episodes, level, out_dir),
        *_authority_section(episodes, level, out_dir),
        *_safety_section(episodes, out_dir),
        *_recovery_section(episodes, level, out_dir),
        *_one_variant_note(variants),
        *_demand_section(flows_shown, flow_cell, out_dir),
        *_flow_section(flows_shown, flow_cell, flow_density, flow_penetration, out_dir, colors),
        *_training_section(train, level, out_dir),
        *_capacity_section(episodes, densities, level, out_dir, colors),
        *_timespace_section(timespace_shown, results, out_dir),
        *_trust_section(trust, out_dir),
        *_where_trust_matters_section(episodes, results, level, out_dir),
        Heading(f"Every cell (mean ± {level * 100:g} % CI half-width over seeds)"),
        cells_table(cells),
        Para(f"The same table as CSV, with full precision and per-metric seed counts: [{CELLS_CSV}]({CELLS_CSV}). "
             "A cell with one seed has no interval (`± n/a`). `n/a` alone means no seed has a value for that metric."),
    ]
    report = out_dir / REPORT_MD
    report.write_text(render_markdown(blocks), encoding="utf-8")
    (out_dir / REPORT_HTML).write_text(render_html(blocks, out_dir, "Trust-MARL results report"), encoding="utf-8")
    return report


def build_training_report(paths: Sequence[Path], out_dir: Path, *, level: float = CI_LEVEL) -> Path:
    """The report of training folders (`trustmarl train`) and curve files alone: Figure 4 and its table."""
    paths = [Path(p) for p in paths]
    out_dir = Path(out_dir)
    warnings: list[str] = []
    train = load_training(training_files(paths, warnings_out=warnings), warnings_out=warnings)
    if train is None:
        raise ResultsError(f"{', '.join(map(str, paths))}: no readable training curves "
                           "(runs/**/training.parquet or training.parquet)")
    _make_dir(out_dir)
    blocks: list[Block] = [
        Heading("Trust-MARL training report", 1),
        Para("Sources: " + ", ".join(f"`{p}`" for p in paths)),
        Para(f"{train.groupby(['algorithm', 'method', 'seed']).ngroups} trainings, {len(train)} training episodes."),
        *_warnings_section(warnings),
        *_training_section(train, level, out_dir),
    ]
    report = out_dir / REPORT_MD
    report.write_text(render_markdown(blocks), encoding="utf-8")
    (out_dir / REPORT_HTML).write_text(render_html(blocks, out_dir, "Trust-MARL training report"), encoding="utf-8")
    return report


def cells_table(cells: pd.DataFrame):
    """The table of `complete_cells` rows: `mean ± half-width`, or "missing"."""
    cells = with_variant(cells)
    header = [*_variant_header(cells), "Method", "CAV penetration (%)", "Density (veh/h)", "Seeds", *METRICS.values()]
    rows = []
    for row in cells.itertuples(index=False):
        row = row._asdict()
        if row["missing"]:
            values = ["missing"] * len(METRICS)
        else:
            values = [_mean_pm(row[f"{m}_mean"], row[f"{m}_ci_half_width"]) for m in METRICS]
        rows.append([*_variant_cell(cells, row[VARIANT]), str(row["method"]), f"{row['penetration']:g}",
                     f"{row['density']:g}", str(row["n_seeds"]), *values])
    return table(header, rows)


def _variant_header(frame: pd.DataFrame) -> list[str]:
    """The Variant column of a table, where the results come from a matrix with variants (else none)."""
    return ["Variant"] if has_variants(frame) else []


def _variant_cell(frame: pd.DataFrame, variant: str) -> list[str]:
    return [str(variant)] if has_variants(frame) else []


def _of_variant(frame: pd.DataFrame | None, variant: str) -> pd.DataFrame | None:
    """The rows of one variant, or None when there are none (a section then says it has no data)."""
    rows = None if frame is None else frame[frame[VARIANT] == variant]
    return None if rows is None or rows.empty else rows


def _one_variant_note(variants: list[str]) -> list[Block]:
    if len(variants) < 2:
        return []
    return [Para(f"The demand, flow and time-space figures below show variant `{variants[0]}`, the first of "
                 f"{len(variants)}: each variant is another scenario, so they are never pooled.")]


def _mean_pm(mean: float, half: float, digits: int = 2) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "n/a"
    return f"{mean:.{digits}f} ± n/a" if math.isnan(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


def _make_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create report folder {out_dir}: {exc.strerror or exc}") from exc


def _choose_flow_cell(
    flows: pd.DataFrame | None, density: float | None, penetration: float | None
) -> tuple[float, float] | None:
    """The (density, penetration) of the flow figure, or None when flows has no row there."""
    if flows is None or flows.empty:
        return None
    density = float(flows["density"].max()) if density is None else float(density)
    at_density = flows[flows["density"] == density]
    if at_density.empty:
        return None
    penetration = float(at_density["penetration"].max()) if penetration is None else float(penetration)
    if at_density[at_density["penetration"] == penetration].empty:
        return None
    return density, penetration


def _coverage(results: Results, episodes, cells, methods, penetrations, densities) -> list[Block]:
    n_missing = int(cells["missing"].sum())
    variants = sorted(with_variant(episodes)[VARIANT].unique())
    items = [
        *([f"Variants: {', '.join(variants)}"] if has_variants(episodes) else []),
        f"Methods: {', '.join(methods)}",
        f"CAV penetrations (%): {', '.join(f'{p:g}' for p in penetrations)}",
        f"Densities (veh/h): {', '.join(f'{d:g}' for d in densities)}",
        f"Seeds: {', '.join(str(s) for s in sorted(episodes['seed'].unique()))}",
        f"Episodes: {len(episodes)}",
        f"Cells (method × penetration × density): {len(cells) - n_missing} of {len(cells)} with data"
        + (f", {n_missing} missing" if n_missing else ""),
    ]
    if len(results.sources) > 1:
        items.append(f"Folders merged: {len(results.sources)}; jobs found in more than one counted once: "
                     f"{results.n_duplicate_jobs}")
    if results.n_failures:
        items.append(f"Failed jobs: {results.n_failures} (records in `_failures/`)")
    kernels = blas_kernels_of_jobs(results.sources, episodes["job_id"])
    if kernels:
        recorded = [k for k in kernels if k != "not recorded"]
        items.append("BLAS kernels (a learned method's numbers follow them under `policy_arithmetic: blas`): "
                     + "; ".join(f"{kernel} ({n} job{'' if n == 1 else 's'})" for kernel, n in kernels.items())
                     + (". More than one: learned results from different kernels differ in their last digits, "
                        "near capacity by whole runs, unless they ran with `policy_arithmetic: fixed-order`"
                        if len(recorded) > 1 else ""))
    return [Heading("What this run covers"), Bullets(tuple(items))]


def _warnings_section(warnings: list[str]) -> list[Block]:
    return [Heading("Warnings"), Bullets(tuple(warnings))] if warnings else []


def _zero_note(penetrations: list[float], differs: bool) -> str:
    if 0.0 not in penetrations:
        return "These results have no 0 % penetration cells."
    if differs:
        return (
            "**Note on 0 % penetration:** with no CAVs every method should drive the same traffic for a seed, "
            "but here the methods' values differ on a shared seed. They are drawn per method, as measured; "
            "the difference points to a controller or seeding effect worth checking."
        )
    return (
        "**Note on 0 % penetration:** with no CAVs every method drives the same traffic, and the values agree "
        f"seed by seed. The figure therefore draws one black marker, \"{SHARED_ZERO_LABEL}\", per density "
        "instead of identical per-method points (its interval pools all seeds run at 0 %); dotted lines join it "
        "to each method's first CAV penetration. The table below still lists every method's 0 % cell."
    )


def _paper_section(verdicts: list[paper.Verdict], level: float) -> list[Block]:
    shown = any(v.variant for v in verdicts)
    rows = [(*([v.variant] if shown else []), f"{v.claim.claim} ({v.claim.section})", v.claim.paper, v.measured,
             f"**{v.verdict}**", v.why) for v in verdicts]
    return [
        Heading("Paper vs measured"),
        Para("Each headline number of the paper next to this run's. Cell claims are judged on their direction: "
             f"supported when the paired difference to `{BASELINE_METHOD}` (same seed, same cell) has a "
             f"{level * 100:g} % CI that excludes zero on the paper's side. \"not comparable\" names what is missing. "
             f"Table: [{PAPER_CSV}]({PAPER_CSV})."),
        table([*(["Variant"] if shown else []), "Claim (where)", "Paper", "Measured", "Verdict", "Why"], rows),
    ]


def _reduction_section(episodes: pd.DataFrame, densities: list[float], level: float, out_dir: Path) -> list[Block]:
    """Table 3: each method against the rule-based baseline at the highest density, both readings."""
    title = Heading("Reductions relative to the rule-based baseline (Table 3)")
    if BASELINE_METHOD not in set(episodes["method"]) or not densities:
        return [title, Para(f"The `{BASELINE_METHOD}` baseline is not in these results, so there is no reduction table.")]
    density = max(densities)
    data = reduction_table(episodes, density=density, level=level)
    if data.empty or not data["n_pairs"].any():
        return [title, Para(f"No method shares a CAV penetration and seed with `{BASELINE_METHOD}` at {density:g} veh/h.")]
    data.to_csv(out_dir / TABLE3_CSV, index=False)
    labels = {m: label.split(" (")[0] for m, label in METRICS.items()}
    header = [*_variant_header(data), "Method", "Pairs", *(f"{labels[m]} red. (%)" for m in METRICS),
              *(f"{labels[m]}: method / {BASELINE_METHOD}" for m in METRICS)]
    rows = []
    for row in data.itertuples(index=False):
        values = row._asdict()
        reductions = [_mean_pm(values[f"{m}_reduction_pct"], values[f"{m}_ci_half_width"]) for m in METRICS]
        absolute = [f"{_mean_pm(values[f'{m}_abs_mean'], values[f'{m}_abs_ci_half_width'])} / "
                    f"{_fmt(values[f'{m}_base_mean'])}" for m in METRICS]
        rows.append([*_variant_cell(data, row.variant), row.method, str(row.n_pairs), *reductions, *absolute])
    return [
        title,
        Para(f"At {density:g} veh/h (the highest density here), paired by CAV penetration (above 0 %) and seed with "
             f"`{BASELINE_METHOD}`: reduction = 100 × (baseline − method) / baseline per pair, then the mean ± "
             f"{level * 100:g} % CI half-width over pairs. Positive values mean the method does better. The last "
             "columns give the absolute values behind each reduction: the method's mean ± CI over the same pairs, "
             "and the baseline's mean."),
        Para("**Which reading of the paper's Table 3.** Its header calls the numbers reductions, but Section 6.1 "
             "says Trust-MARL \"cuts collisions to 1.2 %\", an absolute rate, and ranks Trust-MARL best although "
             "its numbers are the smallest. This report reads the table's ordering as the text does (Trust-MARL "
             "best, then MARL + Game Theory, MARL, Game Theory), measures reductions as the header says, and shows "
             "both numbers: the reduction and the absolute rates it comes from. Under the header's literal reading "
             "(bigger reduction is better) the paper's own ranking would be reversed."),
        table(header, rows),
        Para(f"CSV: [{TABLE3_CSV}]({TABLE3_CSV})."),
    ]


def _fmt(value: float, digits: int = 2) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _paired_section(episodes: pd.DataFrame, baseline: str, level: float, out_dir: Path) -> list[Block]:
    title = Heading(f"Paired comparisons against `{baseline}`")
    if baseline not in set(episodes["method"]):
        return [title, Para(f"The `{baseline}` baseline is not in these results, so there is nothing to pair with.")]
    diffs = paired_differences(episodes, baseline=baseline, level=level)
    if diffs.empty:
        return [title, Para(f"No method shares a cell (CAV penetration above 0 %) and seed with `{baseline}`.")]
    csv_name = paired_csv_name(baseline)
    diffs.to_csv(out_dir / csv_name, index=False)
    header = [*_variant_header(diffs), "Method", "CAV penetration (%)", "Density (veh/h)", "Pairs",
              *(label for m, label in PAIRED_METRICS.items() if m in set(diffs["metric"]))]
    rows = []
    for (variant, method, penetration, density), group in diffs.groupby(CELL_KEYS, sort=True):
        by_metric = group.set_index("metric")
        cells = []
        for metric in PAIRED_METRICS:
            if metric not in set(diffs["metric"]):
                continue
            if metric not in by_metric.index:
                cells.append("n/a")
                continue
            r = by_metric.loc[metric]
            text = _mean_pm(r["mean_diff"], r["ci_half_width"])
            cells.append(f"**{text}**" if r["excludes_zero"] else text)
        rows.append([*_variant_cell(diffs, variant), method, f"{penetration:g}", f"{density:g}",
                     str(int(group["n_pairs"].max())), *cells])
    return [
        title,
        Para(f"Method minus `{baseline}`, seed by seed in the same cell (same arrivals and drivers): mean "
             f"difference ± {level * 100:g} % CI half-width over the seed pairs. **Bold**: the CI excludes zero. "
             "Negative is better for collisions, travel time, jerk and delay; positive for throughput. "
             "0 % cells are left out (every method drives the same traffic there). "
             f"CSV with the interval bounds and both means: [{csv_name}]({csv_name})."),
        table(header, rows),
    ]


TRUST_CHANGED_CSV = "trust_changed_games.csv"
NO_TRUST_TWIN = {"trust-marl": "marl-gt", "trust-sensitive-hv": "game-theory"}
"""Each method whose games are typed by trust, and the method whose games are typed the same way without it."""


def trust_changed_summary(episodes: pd.DataFrame, level: float = CI_LEVEL) -> pd.DataFrame:
    """Per (variant, method, penetration, density) with trust-typed games: the seeds, the games typed by trust and
    those trust changed (summed over seeds), their pooled share, and the per-episode `trust_changed_games_share`'s
    mean and CI half-width over seeds (docs/decisions/trust_changed_games.md). Empty for results without the count."""
    if "n_trust_typed_games" not in episodes.columns:
        return pd.DataFrame()
    typed = with_variant(episodes[episodes["n_trust_typed_games"] > 0])
    rows = []
    for key, group in typed.groupby(CELL_KEYS, sort=True):
        games, changed = int(group["n_trust_typed_games"].sum()), int(group["n_trust_changed_games"].sum())
        rows.append({**dict(zip(CELL_KEYS, key, strict=True)), "n_seeds": group["seed"].nunique(),
                     "n_trust_typed_games": games, "n_trust_changed_games": changed,
                     "pooled_share": changed / games, "share_mean": float(group["trust_changed_games_share"].mean()),
                     "share_ci_half_width": ci_half_width(group["trust_changed_games_share"], level)})
    return pd.DataFrame(rows)


def _trust_changed_section(episodes: pd.DataFrame, level: float, out_dir: Path) -> list[Block]:
    summary = trust_changed_summary(episodes, level)
    if summary.empty:
        return []
    summary.to_csv(out_dir / TRUST_CHANGED_CSV, index=False)
    rows = [[*_variant_cell(summary, r[VARIANT]), r["method"], f"`{NO_TRUST_TWIN.get(r['method'], '?')}`",
             f"{r['penetration']:g}", f"{r['density']:g}", str(r["n_seeds"]), str(r["n_trust_typed_games"]),
             f"{100.0 * r['pooled_share']:.1f}",
             _mean_pm(100.0 * r["share_mean"], 100.0 * r["share_ci_half_width"], 1)]
            for _, r in summary.iterrows()]
    return [
        Heading("Which decisions trust changed"),
        Para("Beside the paired differences: of the lane-change games a trust-typed method played in the collection "
             "window, the share whose solution trust changed. Each is solved again on the same state typed without "
             "trust, as the method without trust types it (the CAV partner cooperative, the human one at T(0)), and "
             "counts where the game type, the change accepted or refused, or the planned accelerations differ "
             "(by more than 0.1 m/s²; docs/decisions/trust_changed_games.md). Pooled: changed over typed games of all "
             f"seeds; per episode: mean ± {level * 100:g} % CI over seeds. Methods without trust have none. "
             f"CSV: [{TRUST_CHANGED_CSV}]({TRUST_CHANGED_CSV})."),
        table([*_variant_header(summary), "Method", "Typed without trust as", "CAV penetration (%)",
               "Density (veh/h)", "Seeds", "Trust-typed games", "Changed (%, pooled)", "Changed (%, per episode)"],
              rows),
    ]


AUTHORITY_METRICS = (  # (column, label, digits): the learned methods' authority (metrics/authority.py, shield.py)
    ("bound_share", "bound_share", 2),
    ("speed_cap_share", "of which at the speed cap", 2),
    ("shield_share", "shield_share", 2),
    ("accel_vs_idm_rms_mps2", "accel − own IDM, RMS (m/s²)", 2),
    ("policy_lane_change_share", "policy's own lane changes", 2),
)


def authority_summary(episodes: pd.DataFrame, level: float = CI_LEVEL) -> pd.DataFrame:
    """Per learned (method, penetration, density): the mean and CI half-width over seeds of each authority column
    (rows with a `shield_share`, i.e. the learned methods; columns a file written before them lacks read NaN)."""
    columns = [name for name, _, _ in AUTHORITY_METRICS if name in episodes.columns]
    learned = episodes[episodes["shield_share"].notna()] if "shield_share" in columns else episodes.iloc[:0]
    rows = []
    for key, group in with_variant(learned).groupby(CELL_KEYS, sort=True):
        row = {**dict(zip(CELL_KEYS, key, strict=True)), "n_seeds": group["seed"].nunique()}
        for name in columns:
            row[f"{name}_mean"] = float(group[name].mean())
            row[f"{name}_ci_half_width"] = ci_half_width(group[name], level)
        rows.append(row)
    return pd.DataFrame(rows)


SAFETY_EVENTS = (  # (episodes column, label): what SUMO reports as unsafe (docs/metrics.md)
    ("n_collisions", "collisions"),
    ("n_teleports", "teleports"),
    ("n_emergency_brakings", "emergency brakings"),
)


def safety_events(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per (method, penetration, density): seeds, and for each SUMO safety event its total over the seeds and the
    number of seeds with at least one (`<event>_total`, `<event>_seeds`). Counts, not rates: one teleport is news."""
    columns = [name for name, _ in SAFETY_EVENTS if name in episodes.columns]
    rows = []
    for key, group in with_variant(episodes).groupby(CELL_KEYS, sort=True):
        row = {**dict(zip(CELL_KEYS, key, strict=True)), "n_seeds": group["seed"].nunique()}
        for name in columns:
            row[f"{name}_total"] = int(group[name].sum())
            row[f"{name}_seeds"] = int(group.loc[group[name] > 0, "seed"].nunique())
        rows.append(row)
    return pd.DataFrame(rows)


def _safety_section(episodes: pd.DataFrame, out_dir: Path) -> list[Block]:
    summary = safety_events(episodes)
    if summary.empty:
        return []
    summary.to_csv(out_dir / SAFETY_CSV, index=False)
    shown = [(name, label) for name, label in SAFETY_EVENTS if f"{name}_total" in summary.columns]
    rows = [[*_variant_cell(summary, r[VARIANT]), r["method"], f"{r['penetration']:g}", f"{r['density']:g}",
             str(r["n_seeds"]), *(f"{r[f'{name}_total']} ({r[f'{name}_seeds']})" for name, _ in shown)]
            for _, r in summary.iterrows()]
    return [
        Heading("Safety events"),
        Para("What SUMO reports per cell (collisions after the warm-up, teleports and emergency brakings over the "
             "whole episode): the total over the seeds, and in brackets how many seeds had at least one "
             f"(docs/metrics.md). CSV: [{SAFETY_CSV}]({SAFETY_CSV})."),
        table([*_variant_header(summary), "Method", "CAV penetration (%)", "Density (veh/h)", "Seeds",
               *(label for _, label in shown)], rows),
    ]


def _authority_section(episodes: pd.DataFrame, level: float, out_dir: Path) -> list[Block]:
    summary = authority_summary(episodes, level)
    if summary.empty:
        return []
    summary.to_csv(out_dir / AUTHORITY_CSV, index=False)
    shown = [(name, label, digits) for name, label, digits in AUTHORITY_METRICS if f"{name}_mean" in summary.columns]
    rows = [[*_variant_cell(summary, r[VARIANT]), r["method"], f"{r['penetration']:g}", f"{r['density']:g}",
             str(r["n_seeds"]),
             *(_mean_pm(r[f"{name}_mean"], r[f"{name}_ci_half_width"], digits) for name, _, digits in shown)]
            for _, r in summary.iterrows()]
    return [
        Heading("How much of the learned driving is the policy's"),
        Para("Per learned cell, over the collection window's CAV decisions (docs/metrics.md): `bound_share`, the sent "
             "acceleration at an end of its realisable range, and the part of it at a top the speed cap sets (free-flow "
             "cruising); `shield_share`, what ran differs from what was sent; "
             "the RMS of the realised acceleration minus the CAV's own IDM acceleration; and the share of executed "
             f"lane changes the policy proposed where MOBIL wanted none. Mean ± {level * 100:g} % CI over seeds. "
             f"CSV: [{AUTHORITY_CSV}]({AUTHORITY_CSV})."),
        table([*_variant_header(summary), "Method", "CAV penetration (%)", "Density (veh/h)", "Seeds",
               *(label for _, label, _ in shown)], rows),
    ]


def _recovery_section(episodes: pd.DataFrame, level: float, out_dir: Path) -> list[Block]:
    title = Heading("Recovery after a drop in CAV penetration (Table 4)")
    if RECOVERY_STATUS not in episodes.columns:
        return [title, Para("No recovery columns in these episodes (they come from runs with a penetration "
                            "schedule, experiments/recovery.yaml).")]
    summary = recovery_summary(episodes, level)
    if summary.empty:
        return [title, Para("No episode here has a recovery measurement (no penetration shift in these runs).")]
    summary.to_csv(out_dir / RECOVERY_CSV, index=False)
    rows = []
    for r in summary.itertuples(index=False):
        if r.n_recovered:
            time = _mean_pm(r.recovery_mean_s, r.recovery_ci_half_width, 0) + f" (median {r.recovery_median_s:.0f})"
        elif r.n_beyond_horizon:
            time = "> horizon"
        else:
            time = "no drop"
        rows.append([*_variant_cell(summary, r.variant), r.method, f"{r.penetration:g}", f"{r.density:g}",
                     str(r.n_seeds), time, f"{r.n_recovered} / {r.n_beyond_horizon} / {r.n_no_drop}", r.per_seed])
    return [
        title,
        Para("Time until mainline throughput is back to at least 90 % of its pre-shift value (Section 6.2.5). The "
             f"mean ± {level * 100:g} % CI (and the median) are over the seeds that recovered; a run that did not "
             "recover within the horizon is \"> horizon\", one whose throughput never fell below 90 % is \"no "
             f"drop\", never a number. CSV: [{RECOVERY_CSV}]({RECOVERY_CSV})."),
        table([*_variant_header(summary), "Method", "CAV penetration (%)", "Density (veh/h)", "Seeds",
               "Recovery time (s)",
               "Recovered / > horizon / no drop", "Per seed"], rows),
    ]


def _demand_section(flows: pd.DataFrame | None, flow_cell, out_dir: Path) -> list[Block]:
    title = Heading("Demand profile (Figure 6)")
    if flows is None or flow_cell is None:
        return [title, Para("No readable flows table in these results, so no demand profile.")]
    present = set(flows[flows["density"] == flow_cell[0]]["group"])
    if not present & {"upstream", "ramp"}:
        return [title, Para(f"No upstream or ramp detector data at {flow_cell[0]:g} veh/h.")]
    plot_demand(flows, out_dir / DEMAND_PNG, density=flow_cell[0])
    return [
        title,
        Image("Demand profile: mainline and ramp inflow over time", DEMAND_PNG),
        Para(f"Measured inflow at density {flow_cell[0]:g} veh/h: the upstream mainline detectors and the ramp "
             "detectors, every run at that density pooled (demand does not depend on the method)."),
    ]


def _flow_section(flows, flow_cell, density, penetration, out_dir: Path, colors) -> list[Block]:
    title = Heading("Flow over time (Figure 7)")
    if flows is None:
        return [title, Para("No readable flows table in these results.")]
    if flow_cell is None:
        wanted = f"density {'highest' if density is None else format(density, 'g')}" + (
            "" if penetration is None else f", penetration {penetration:g} %"
        )
        return [title, Para(f"No flow data for {wanted}.")]
    plot_flows(flows, out_dir / FLOWS_PNG, density=flow_cell[0], penetration=flow_cell[1], colors=colors)
    groups = ", ".join(f"{name.lower()} (`{g}`)" for g, name in FLOW_GROUPS.items())
    return [
        title,
        Image("Flow over time", FLOWS_PNG),
        Para(f"Density {flow_cell[0]:g} veh/h at {flow_cell[1]:g} % CAV penetration; three panels, {groups}, one "
             "line per method, mean over seeds per interval; n in the legend is the number of seeds."),
    ]


def _training_section(train: pd.DataFrame | None, level: float, out_dir: Path) -> list[Block]:
    title = Heading("Training reward (Figure 4)")
    if train is None:
        return [title, Para("No training curves (no `training/*.parquet` in the folders and none given).")]
    reward = training_reward_column(train)
    common = reward == COMMON_RETURN
    curves = training_curves(train, level, reward=reward)
    curves.to_csv(out_dir / TRAINING_CSV, index=False)
    stages = train.groupby("stage")["env_steps"].min().sort_values()
    stage_starts = {str(k): float(v) for k, v in stages.items()} if len(stages) > 1 else {}
    plot_training(curves, out_dir / TRAINING_PNG, stage_starts=stage_starts, level=level,
                  ylabel="episodic common return (trust-marl's Eq 7)" if common else "episodic reward")
    which = ("Every line is scored by one reward, the common return: trust-marl's Eq 7 (trust-weighted Eq 12, "
             "λ of Eq 13), as the paper's baselines share one reward structure (column `common_return`)."
             if common else "Each line is scored by its own method's reward (these curves have no "
             "`common_return` column: trained before 0.4.0).")
    # Each line at its last common step, highest reward first (how Figure 4 is read: which line ends on top).
    final = (curves.sort_values("env_steps").groupby(["algorithm", "method"]).tail(1)
             .sort_values(["mean", "algorithm", "method"], ascending=[False, True, True]))
    rows = [[r.algorithm, r.method, str(r.n_seeds), f"{r.env_steps:.0f}", _mean_pm(r.mean, r.ci_half_width)]
            for r in final.itertuples(index=False)]
    return [
        title,
        Image("Episodic training reward against environment steps", TRAINING_PNG),
        Para(which),
        Para(f"Mean over training seeds with its {level * 100:g} % CI, each seed's curve interpolated onto a common "
             "step grid over the steps every seed reached; dotted lines mark where each curriculum stage starts. "
             f"CSV: [{TRAINING_CSV}]({TRAINING_CSV})."),
        table(["Algorithm", "Method", "Seeds", "Last common step", "Episodic reward there"], rows),
    ]


def _capacity_section(episodes: pd.DataFrame, densities: list[float], level: float, out_dir: Path,
                      colors) -> list[Block]:
    title = Heading("Capacity curves: throughput, delay and conflicts against demand")
    if len(densities) < 2:
        return [title, Para("Only one density in these results, so no curve against demand.")]
    cav = episodes[episodes["penetration"] > 0] if (episodes["penetration"] > 0).any() else episodes
    cells = summarize_cells(cav, metrics=tuple(CAPACITY_METRICS), level=level)
    cells.to_csv(out_dir / CAPACITY_CSV, index=False)
    plot_capacity(cells, CAPACITY_METRICS, out_dir / CAPACITY_PNG, colors=colors, level=level)
    return [
        title,
        Image("Throughput, delay and conflict rate against demand", CAPACITY_PNG),
        Para("Per CAV penetration (columns) and method (lines): mainline throughput (`mainline_throughput_vph`), "
             "mean delay (`mean_delay_s`) and conflict rate (100 × `n_conflicts` / `n_merges` per episode), mean "
             f"over seeds with its {level * 100:g} % CI. experiments/capacity.yaml runs demand up to and past the "
             f"merge's capacity. CSV: [{CAPACITY_CSV}]({CAPACITY_CSV})."),
    ]


def _timespace_section(timespace: pd.DataFrame | None, results: Results, out_dir: Path) -> list[Block]:
    title = Heading("Time-space diagram of the merge zone")
    if timespace is None:
        return [title, Para("No `timespace` table in these results: set `scenario.timespace.enabled: true` in a "
                            "matrix to record it.")]
    keys = timespace.groupby(["density", "penetration"]).size().index
    density = max(d for d, _ in keys)
    penetration = max(p for d, p in keys if d == density)
    cell = timespace[(timespace["density"] == density) & (timespace["penetration"] == penetration)]
    jobs = {}
    for method, rows in cell.groupby("method"):
        seed = int(rows["seed"].min())
        jobs[str(method)] = (str(rows[rows["seed"] == seed]["job_id"].iloc[0]), seed)
    geometry = job_geometry(results.sources, next(iter(jobs.values()))[0])
    marks = ()
    if geometry is not None and "merge_position_m" in geometry and "accel_lane_length_m" in geometry:
        start = float(geometry["merge_position_m"])
        marks = (start, start + float(geometry["accel_lane_length_m"]))
    plot_timespace(cell, jobs, out_dir / TIMESPACE_PNG, marks_m=marks)
    return [
        title,
        Image("Time-space diagram: mean speed over position and time", TIMESPACE_PNG),
        Para(f"Density {density:g} veh/h, {penetration:g} % CAV, one seed per method (the lowest it ran): mean speed "
             "of the mainline lanes per time bin and corridor-position bin, from every vehicle's speed at each "
             "decision step. Dashed lines: start and end of the acceleration lane. Slow (red) bands running "
             "upstream over time are the waves a merge sets off."),
    ]


def _trust_section(trust: pd.DataFrame | None, out_dir: Path) -> list[Block]:
    title = Heading("Trust over time (Section 4.2)")
    if trust is None or mean_trust(trust).empty:
        return [title, Para("No trust data in these results (no readable `trust` table, or no CAV met a neighbour).")]
    plot_trust(trust, out_dir / TRUST_PNG)
    rows = []
    for (variant, method), group in with_variant(trust).groupby([VARIANT, "method"]):
        games, coop = int(group["n_games"].sum()), int(group["n_cooperative_games"].sum())
        obs = int(group["n_observations"].sum())
        good = float((group["cooperative_observation_share"].fillna(0.0) * group["n_observations"]).sum())
        rows.append([*_variant_cell(trust, variant), method, str(games),
                     f"{100.0 * coop / games:.1f}" if games else "n/a", str(obs),
                     f"{100.0 * good / obs:.1f}" if obs else "n/a"])
    return [
        title,
        Image("Trust over time by driving style", TRUST_PNG),
        Para("Mean trust T_ij of CAVs towards a neighbour right after each interaction with it, by the "
             "neighbour's true style (used for this plot only, never by a controller), pooled over penetrations, "
             f"densities{', variants' if has_variants(trust) else ''} and seeds. Dots are single intervals; "
             "lines are their moving average over "
             f"{TRUST_SMOOTHING} intervals, weighted by the number of observations. The dashed line is τ = 0.4: "
             "below it a CAV plays non-cooperatively."),
        table([*_variant_header(trust), "Method", "Games", "Cooperative games (%)", "δ observations", "δ = 1 (%)"],
              rows),
        *_deceptive_trust_blocks(trust, out_dir),
    ]


DECEPTIVE_CSV = "trust_deceptive.csv"


def deceptive_trust(trust: pd.DataFrame) -> pd.DataFrame:
    """Per (variant, method): trust towards deceptive drivers before and after their switch, each the mean T_ij
    right after every δ observation (pooled over intervals, cells and seeds, weighted by observations), with the
    number of observations; an observation is "after" when the driver switched before its step
    (docs/decisions/deceptive_drivers.md). Empty where no deceptive driver was observed."""
    columns = [f"{kind}_trust_deceptive_{phase}" for phase in ("before", "after") for kind in ("mean", "n")]
    if any(name not in trust for name in columns):
        return pd.DataFrame()
    rows = []
    for (variant, method), group in with_variant(trust).groupby([VARIANT, "method"]):
        row = {VARIANT: variant, "method": method}
        for phase in ("before", "after"):
            n = group[f"n_trust_deceptive_{phase}"].fillna(0).to_numpy()
            mean = group[f"mean_trust_deceptive_{phase}"].fillna(0.0).to_numpy()
            row[f"n_{phase}"] = int(n.sum())
            row[f"trust_{phase}"] = float((mean * n).sum() / n.sum()) if n.sum() else float("nan")
        rows.append(row)
    frame = pd.DataFrame(rows)
    return frame[(frame["n_before"] + frame["n_after"]) > 0].reset_index(drop=True)


def _deceptive_trust_blocks(trust: pd.DataFrame, out_dir: Path) -> list[Block]:
    summary = deceptive_trust(trust)
    if summary.empty:
        return []
    summary.to_csv(out_dir / DECEPTIVE_CSV, index=False)
    shown = lambda value: "n/a" if math.isnan(value) else f"{value:.3f}"  # noqa: E731
    rows = [[*_variant_cell(trust, r[VARIANT]), r["method"], shown(r["trust_before"]), str(r["n_before"]),
             shown(r["trust_after"]), str(r["n_after"])] for _, r in summary.iterrows()]
    return [
        Para("Trust towards deceptive drivers before and after their switch: the mean T_ij right after each δ "
             "observation of one, split by whether it had switched before that step (what was judged was then "
             "driven by its switched traits), pooled over intervals, cells and seeds "
             f"(docs/decisions/deceptive_drivers.md). CSV: [{DECEPTIVE_CSV}]({DECEPTIVE_CSV})."),
        table([*_variant_header(trust), "Method", "Trust before", "Observations before", "Trust after",
               "Observations after"], rows),
    ]


WHERE_TRUST_MATTERS_CSV = "where_trust_matters.csv"
TRUST_SINCE_SWITCH_CSV = "trust_since_switch.csv"
TRUST_SINCE_SWITCH_PNG = "trust_since_switch.png"
SENSITIVITY_CSV = "sensitivity.csv"
SENSITIVITY_PNG = "sensitivity.png"


def _where_trust_matters_section(episodes: pd.DataFrame, results: Results, level: float,
                                 out_dir: Path) -> list[Block]:
    """Issue 29's study: trust's paired differences and verdicts, trust around a deceptive driver's switch, and the
    metrics against α̂ and τ (docs/decisions/where_trust_matters.md)."""
    specs = job_specs(results.sources, episodes["job_id"])
    settings = trust_settings(specs)
    lacking = int((~episodes["job_id"].isin(list(specs))).sum())
    diffs = where_trust_matters(episodes, settings, level=level)
    pairs = " and ".join(f"`{a}` − `{b}`" for a, b in TRUST_CONTRASTS)
    blocks: list[Block] = [Heading("Where trust matters")]
    if lacking:
        blocks.append(Para(f"{lacking} episode(s) have no readable `_jobs/<job_id>.json`: their trust update, α̂ "
                           "and τ are unknown, so they enter no update comparison, trajectory line or sensitivity "
                           "point."))
    if diffs.empty:
        blocks.append(Para(f"No variant holds both methods of {pairs}, nor two runs of one method that differ only "
                           "in `trust.update`, so there is nothing to pair."))
    else:
        diffs.to_csv(out_dir / WHERE_TRUST_MATTERS_CSV, index=False)
        blocks += [
            Para(f"Per variant and cell, {pairs} (a matrix alias of a method with trust, such as "
                 "`trust-marl-robust`, against the same twin), seed by seed (same arrivals and drivers): mean "
                 f"difference ± {level * 100:g} % CI half-width over the seed pairs. Where two runs of one "
                 "controller and checkpoint differ only in `trust.update` (two variants, or an alias beside its "
                 "method), the other update minus Eq 17, paired the same way; the specs in `_jobs/` say which. "
                 "Every metric here is better when lower. **Verdict**: 'helps' when the whole CI lies below "
                 "zero, 'hurts' when it lies above, 'no difference' when it holds zero (the data cannot tell the "
                 "two apart at this many seeds; it is not a proof of equality), 'too few pairs' under two seed "
                 f"pairs. Each verdict is one {level * 100:g} % interval, with no correction over the many "
                 f"comparisons: about {100 - level * 100:g} % of the comparisons without an effect read 'helps' or "
                 "'hurts' by chance "
                 "(docs/decisions/where_trust_matters.md). "
                 f"CSV with the bounds and both means: [{WHERE_TRUST_MATTERS_CSV}]({WHERE_TRUST_MATTERS_CSV})."),
            _where_trust_matters_table(diffs),
            Para("Verdicts:"),
            Bullets(tuple(_verdict_lines(diffs))),
        ]
    blocks += _trust_since_switch_blocks(results.tables.get("trust_since_switch"), settings, out_dir)
    blocks += _sensitivity_blocks(episodes, settings, level, out_dir)
    return blocks


def _where_trust_matters_table(diffs: pd.DataFrame):
    shown = [m for m in TRUST_STUDY_METRICS if m in set(diffs["metric"])]
    keys = [VARIANT, "baseline_variant", "penetration", "density", "comparison"]
    rows = []
    for (variant, base_variant, penetration, density, comparison), group in diffs.groupby(keys, sort=True):
        by_metric = group.set_index("metric")
        cells = []
        for metric in shown:
            if metric not in by_metric.index:
                cells.append("n/a")
                continue
            r = by_metric.loc[metric]
            text = _mean_pm(r["mean_diff"], r["ci_half_width"], 3)
            cells.append(f"**{text}**" if r["verdict"] not in ("no difference", "too few pairs") else text)
        rows.append([_variant_name(variant, base_variant), comparison, f"{penetration:g}", f"{density:g}",
                     str(int(group["n_pairs"].max())), *cells])
    labels = {"collision_rate_pct": "Conflicts (points)", "mean_travel_time_s": "Travel time (s)"}
    return table(["Variant", "Comparison", "CAV penetration (%)", "Density (veh/h)", "Pairs",
                  *(labels.get(m, METRICS.get(m, m)) for m in shown)], rows)


def _variant_name(variant: str, baseline_variant: str) -> str:
    name = lambda v: "(none)" if v == NO_VARIANT else f"`{v}`"  # noqa: E731
    return name(variant) if variant == baseline_variant else f"{name(variant)} vs {name(baseline_variant)}"


def _verdict_lines(diffs: pd.DataFrame) -> list[str]:
    """One line per (variant, cell, comparison): each metric's verdict."""
    lines = []
    keys = [VARIANT, "baseline_variant", "penetration", "density", "comparison"]
    for (variant, base_variant, penetration, density, comparison), group in diffs.groupby(keys, sort=True):
        verdicts = dict(zip(group["metric"], group["verdict"], strict=True))
        words = "; ".join(f"{name}: {verdicts[m]}" for m, name in TRUST_STUDY_METRICS.items() if m in verdicts)
        lines.append(f"{_variant_name(variant, base_variant)}, {penetration:g} % CAV, {density:g} veh/h, "
                     f"{comparison}: {words}")
    return lines


def _trust_since_switch_blocks(table_rows: pd.DataFrame | None, settings: pd.DataFrame,
                               out_dir: Path) -> list[Block]:
    title = Heading("Trust towards deceptive drivers around their switch", 3)
    if table_rows is None or table_rows.empty:
        return [title, Para("No `trust_since_switch` table in these results: it is written by jobs whose traffic "
                            "holds deceptive drivers (`drivers.styles.deceptive`).")]
    curves = trust_since_switch_curves(table_rows, settings)
    curves.to_csv(out_dir / TRUST_SINCE_SWITCH_CSV, index=False)
    taus = settings.loc[settings["job_id"].isin(set(table_rows["job_id"])), "tau"].dropna().unique()
    tau = float(taus[0]) if len(taus) == 1 else 0.4
    plot_trust_since_switch(curves, out_dir / TRUST_SINCE_SWITCH_PNG, tau=tau)
    updates = sorted(set(curves["trust_update"]))
    note = ("" if len(updates) > 1 else f" These results hold one trust update only ({updates[0]}); a sweep over "
            "`trust.update: [ewma, asymmetric]` draws both.")
    return [
        title,
        Image("Mean trust towards deceptive drivers against the time since their switch", TRUST_SINCE_SWITCH_PNG),
        Para("The mean T_ij right after each δ observation of a deceptive driver by a CAV, by the time since that "
             "driver's switch in 5 s bins from 60 s before to 120 s after it (a bin holds (begin, end]; an "
             "observation at the switch's own step judged the honest interval before it, so it lies before), "
             "pooled over cells and seeds, weighted by observations. Solid lines: Eq 17 (`ewma`); dashed: the "
             "robust update (`asymmetric`, docs/decisions/robust_trust.md). One panel per method that drives the "
             "CAVs (a matrix alias such as `trust-marl-robust` beside `trust-marl`), one colour per variant and "
             "row. Bins hold few observations far from the switch: the CSV gives the counts and the drivers behind "
             "each point. "
             f"CSV: [{TRUST_SINCE_SWITCH_CSV}]({TRUST_SINCE_SWITCH_CSV}).{note}"),
        Para(f"How far trust falls at the switch: the mean over the {SWITCH_WINDOW_S:g} s before it and over the "
             f"{SWITCH_WINDOW_S:g} s after it, and the share of the trust before that is kept after. On the same "
             "traffic, trust falls faster under the update that keeps the smaller share."),
        table(["Variant", "Trust update", "Method", "Trust before", "Observations", "Trust after", "Observations",
               "Kept share"],
              [[_variant_name(r[VARIANT], r[VARIANT]), r["trust_update"], r["method"], _fmt(r["trust_before"], 3),
                str(r["n_before"]), _fmt(r["trust_after"], 3), str(r["n_after"]), _fmt(r["kept_share"], 3)]
               for _, r in switch_fall(curves).iterrows()]),
    ]


def _sensitivity_blocks(episodes: pd.DataFrame, settings: pd.DataFrame, level: float, out_dir: Path) -> list[Block]:
    title = Heading("Sensitivity to α̂ and τ", 3)
    cells = sensitivity_cells(episodes, settings, level=level) if len(settings) else pd.DataFrame()
    if cells.empty:
        return [title, Para("No method here was run at two or more (α̂, τ) points of one scenario (a sweep over "
                            "`trust.alpha_hat` and `trust.tau`, experiments/trust-sensitivity.yaml).")]
    cells.to_csv(out_dir / SENSITIVITY_CSV, index=False)
    plot_sensitivity(cells, {m: METRICS[m] for m in TRUST_STUDY_METRICS}, out_dir / SENSITIVITY_PNG, level=level)
    return [
        title,
        Image("Conflicts, travel time and merge-zone jerk against α̂ and τ", SENSITIVITY_PNG),
        Para("Each metric against α̂ (Eq 17's rate), one line per τ (Eq 19's threshold), one column per scenario "
             "(the variant label without its α̂ and τ parts), method and cell: mean over seeds with its "
             f"{level * 100:g} % CI. α̂ and τ are read from each job's spec. Under `trust.update: asymmetric` α̂ "
             f"is not read. CSV: [{SENSITIVITY_CSV}]({SENSITIVITY_CSV})."),
    ]
