"""Build `report.md`, its PNG figures and `cells.csv` from a results folder.

The report is read-only towards the results: it reads `RESULTS/<table>/...`,
counts `RESULTS/_failures/*.json`, and writes only inside `out_dir`. It is meant
to be run while a matrix is still running or after parts of it failed, so
every cell of the observed axes is listed, absent ones as "missing", and no
missing cell, table or detector group stops it. Only a folder without a single
readable episode is an error (`ResultsError`), since then there is nothing to
report.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from trustmarl_cli.errors import OutputError, ResultsError
from trustmarl_cli.report.figures import (
    FLOW_GROUPS,
    SHARED_ZERO_LABEL,
    TRUST_SMOOTHING,
    mean_trust,
    method_colors,
    plot_flows,
    plot_metric_grid,
    plot_trust,
)
from trustmarl_cli.report.load import load_table
from trustmarl_cli.report.stats import (
    BASELINE_METHOD,
    CI_LEVEL,
    JERK_READING,
    METRICS,
    complete_cells,
    pooled_zero_penetration,
    reductions_vs_baseline,
    summarize_cells,
    zero_penetration_differs,
)

REPORT_MD = "report.md"
CELLS_CSV = "cells.csv"
GRID_PNG = "metrics_grid.png"
FLOWS_PNG = "flows.png"
TRUST_PNG = "trust.png"


def build_report(
    results_dir: Path,
    out_dir: Path,
    *,
    flow_density: float | None = None,
    flow_penetration: float | None = None,
    level: float = CI_LEVEL,
) -> Path:
    """Write the report of `results_dir` into `out_dir` and return the path of `report.md`.

    The flow figure shows `flow_density` (default: the highest density with
    flow data) at `flow_penetration` (default: the highest penetration with flow
    data at that density). Skipped files are listed in the report.
    """
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    warnings: list[str] = []
    episodes = load_table(results_dir, "episodes", warnings_out=warnings)
    flows = _load_optional(results_dir, "flows", warnings)
    trust = _load_optional(results_dir, "trust", warnings)  # None for results older than the trust table
    methods = sorted(episodes["method"].unique())
    penetrations = sorted(episodes["penetration"].unique())
    densities = sorted(episodes["density"].unique())
    cells = complete_cells(summarize_cells(episodes, level=level), methods, penetrations, densities)
    cells = cells.sort_values(["density", "penetration", "method"], ignore_index=True)
    differs = zero_penetration_differs(episodes)
    shared = pooled_zero_penetration(episodes, level=level) if 0.0 in penetrations and not differs else None
    flow_methods = [] if flows is None else list(flows["method"].unique())
    colors = method_colors(sorted(set(methods) | set(flow_methods)))

    _make_dir(out_dir)
    plot_metric_grid(cells, out_dir / GRID_PNG, shared_zero=shared, colors=colors, level=level)
    flow_cell = _choose_flow_cell(flows, flow_density, flow_penetration)
    if flow_cell is not None:
        plot_flows(flows, out_dir / FLOWS_PNG, density=flow_cell[0], penetration=flow_cell[1], colors=colors)
    has_trust = trust is not None and not mean_trust(trust).empty
    if has_trust:
        plot_trust(trust, out_dir / TRUST_PNG)
    cells.to_csv(out_dir / CELLS_CSV, index=False)

    duplicates = int(episodes.duplicated(["method", "penetration", "density", "seed"]).sum())
    if duplicates:
        warnings.append(
            f"{duplicates} episode(s) repeat a (method, penetration, density, seed) of another job id; "
            "they are averaged per seed, so each seed counts once"
        )
    lines = [
        "# Trust-MARL on-ramp merging: results report",
        "",
        f"Source: `{results_dir}`",
        "",
        *_coverage(episodes, cells, methods, penetrations, densities, _count_failures(results_dir)),
        *_warnings_section(warnings),
        "## Collision rate, travel time, jerk and delay (Figure 5 style)",
        "",
        f"![Metrics by penetration, one column per density]({GRID_PNG})",
        "",
        f"Jerk row: {JERK_READING} (the reading closest to the paper's, docs/decisions/report.md). "
        "Delay row: travel time minus the free-flow time at the vehicle's own desired speed "
        "(docs/metrics.md).",
        "",
        _zero_note(penetrations, differs),
        "",
        *_flow_section(flows, flow_cell, flow_density, flow_penetration),
        *_trust_section(trust, has_trust),
        *_reduction_section(episodes, densities, level),
        f"## Every cell (mean ± {level * 100:g} % CI half-width over seeds)",
        "",
        *cells_markdown(cells),
        "",
        f"The same table as CSV, with full precision and per-metric seed counts: [{CELLS_CSV}]({CELLS_CSV}).",
        "A cell with one seed has no interval (`± n/a`). `n/a` alone means no seed has a value for that metric.",
        "",
    ]
    report = out_dir / REPORT_MD
    report.write_text("\n".join(lines), encoding="utf-8")
    return report


def cells_markdown(cells: pd.DataFrame) -> list[str]:
    """Markdown table lines of `complete_cells` rows: `mean ± half-width`, or "missing"."""
    header = ["Method", "CAV penetration (%)", "Density (veh/h)", "Seeds", *METRICS.values()]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in cells.itertuples(index=False):
        row = row._asdict()
        if row["missing"]:
            values = ["missing"] * len(METRICS)
        else:
            values = [_mean_pm(row[f"{m}_mean"], row[f"{m}_ci_half_width"]) for m in METRICS]
        keys = [str(row["method"]), f"{row['penetration']:g}", f"{row['density']:g}", str(row["n_seeds"])]
        lines.append("| " + " | ".join(keys + values) + " |")
    return lines


def _mean_pm(mean: float, half: float) -> str:
    if math.isnan(mean):
        return "n/a"
    return f"{mean:.2f} ± n/a" if math.isnan(half) else f"{mean:.2f} ± {half:.2f}"


def _load_optional(results_dir: Path, table: str, warnings: list[str]) -> pd.DataFrame | None:
    """The table, or None when it holds no readable file (partial results are normal)."""
    try:
        return load_table(results_dir, table, warnings_out=warnings)
    except ResultsError:
        return None


def _make_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create report folder {out_dir}: {exc.strerror or exc}") from exc


def _count_failures(results_dir: Path) -> int:
    failures = results_dir / "_failures"
    return len(list(failures.glob("*.json"))) if failures.is_dir() else 0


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


def _coverage(episodes, cells, methods, penetrations, densities, n_failures: int) -> list[str]:
    n_missing = int(cells["missing"].sum())
    lines = [
        "## What this run covers",
        "",
        f"- Methods: {', '.join(methods)}",
        f"- CAV penetrations (%): {', '.join(f'{p:g}' for p in penetrations)}",
        f"- Densities (veh/h): {', '.join(f'{d:g}' for d in densities)}",
        f"- Seeds: {', '.join(str(s) for s in sorted(episodes['seed'].unique()))}",
        f"- Episodes: {len(episodes)}",
        f"- Cells (method × penetration × density): {len(cells) - n_missing} of {len(cells)} with data"
        + (f", {n_missing} missing" if n_missing else ""),
    ]
    if n_failures:
        lines.append(f"- Failed jobs: {n_failures} (records in `_failures/`)")
    return [*lines, ""]


def _warnings_section(warnings: list[str]) -> list[str]:
    if not warnings:
        return []
    return ["## Warnings", "", *(f"- {w}" for w in warnings), ""]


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


def _reduction_section(episodes: pd.DataFrame, densities: list[float], level: float) -> list[str]:
    """Table 3 style: each method against the rule-based baseline at the highest density."""
    title = ["## Reductions relative to the rule-based baseline (Table 3 style)", ""]
    if BASELINE_METHOD not in set(episodes["method"]) or not densities:
        return [*title, f"The `{BASELINE_METHOD}` baseline is not in these results, so there is no reduction table.",
                ""]
    density = max(densities)
    table = reductions_vs_baseline(episodes, density=density, level=level)
    if table.empty or not table["n_pairs"].any():
        return [*title, f"No method shares a CAV penetration and seed with `{BASELINE_METHOD}` at "
                        f"{density:g} veh/h.", ""]
    labels = list(METRICS.values())
    lines = [
        *title,
        f"At {density:g} veh/h (the highest density here), over every CAV penetration above 0 % and seed that "
        f"both the method and `{BASELINE_METHOD}` ran: 100 × (baseline − method) / baseline per pair, then the "
        f"mean ± {level * 100:g} % CI half-width over pairs. Positive values mean the method does better.",
        "",
        "| Method | Pairs | " + " | ".join(f"{label.split(' (')[0]} red. (%)" for label in labels) + " |",
        "|---|---|" + "---|" * len(labels),
    ]
    for row in table.itertuples(index=False):
        values = row._asdict()
        cells = [_mean_pm(values[f"{m}_reduction_pct"], values[f"{m}_ci_half_width"]) for m in METRICS]
        lines.append(f"| {row.method} | {row.n_pairs} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _trust_section(trust: pd.DataFrame | None, has_trust: bool) -> list[str]:
    title = ["## Trust over time (Section 4.2)", ""]
    if not has_trust:
        return [*title, "No trust data in these results (no readable `trust` table, or no CAV met a neighbour).", ""]
    lines = [
        *title,
        f"![Trust over time by driving style]({TRUST_PNG})",
        "",
        "Mean trust T_ij of CAVs towards a neighbour right after each interaction with it, by the "
        "neighbour's true style (used for this plot only, never by a controller), pooled over penetrations, "
        "densities and seeds. Dots are single intervals; lines are their moving average over "
        f"{TRUST_SMOOTHING} intervals, weighted by the number of observations. The dashed line is τ = 0.4: "
        "below it a CAV plays non-cooperatively.",
        "",
        "| Method | Games | Cooperative games (%) | δ observations | δ = 1 (%) |",
        "|---|---|---|---|---|",
    ]
    for method, rows in trust.groupby("method"):
        games, coop = int(rows["n_games"].sum()), int(rows["n_cooperative_games"].sum())
        obs = int(rows["n_observations"].sum())
        good = float((rows["cooperative_observation_share"].fillna(0.0) * rows["n_observations"]).sum())
        coop_pct = f"{100.0 * coop / games:.1f}" if games else "n/a"
        good_pct = f"{100.0 * good / obs:.1f}" if obs else "n/a"
        lines.append(f"| {method} | {games} | {coop_pct} | {obs} | {good_pct} |")
    return [*lines, ""]


def _flow_section(flows, flow_cell, density, penetration) -> list[str]:
    title = ["## Flow over time (Figure 7 style)", ""]
    if flows is None:
        return [*title, "No readable flows table in these results.", ""]
    if flow_cell is None:
        wanted = f"density {'highest' if density is None else format(density, 'g')}" + (
            "" if penetration is None else f", penetration {penetration:g} %"
        )
        return [*title, f"No flow data for {wanted}.", ""]
    groups = ", ".join(FLOW_GROUPS)
    return [
        *title,
        f"![Flow over time]({FLOWS_PNG})",
        "",
        f"Density {flow_cell[0]:g} veh/h at {flow_cell[1]:g} % CAV penetration; flow per detector group "
        f"({groups}), mean over seeds per interval; n in the legend is the number of seeds.",
        "",
    ]
