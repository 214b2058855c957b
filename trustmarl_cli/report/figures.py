"""The report's PNG figures: the Figure 5-style metric grid and the Figure 7-style flow plot.

Each function builds a `matplotlib.figure.Figure` bound to an Agg canvas inside
the call. That selects the Agg backend for this figure only, without
`matplotlib.use` or pyplot: importing this module changes no global state, the
report renders on a headless machine, and no figure stays registered in pyplot
after the file is written. matplotlib itself is imported inside the functions so
that importing the report package stays cheap.

Both functions take the statistics as DataFrames (from `stats`) and draw
missing values as gaps, never failing on them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from trustmarl_cli.report.stats import CI_LEVEL, METRICS, NO_VARIANT, VARIANT, rolling_weighted_mean, with_variant

FLOW_GROUPS: dict[str, str] = {
    "bottleneck": "Bottleneck flow",
    "ramp": "Ramp inflow",
    "downstream": "Mainline downstream throughput",
}
"""Detector groups of the flow plot, left to right, with their titles (paper Figure 7)."""

SHARED_ZERO_LABEL = "all methods (0 % CAV, same traffic)"
MISSING_LABEL = "missing cell"
TRUST_SMOOTHING = 5  # intervals in the trust plot's moving average (5 min at the default 60 s period)


def method_colors(methods: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """A stable colour per method (tab10 in sorted order), shared by both figures."""
    from matplotlib import colormaps

    palette = colormaps["tab10"]
    return {method: palette(i % 10) for i, method in enumerate(sorted(methods))}


def _variant_columns(cells: pd.DataFrame, axis: str) -> list[tuple[str, float]]:
    """The grid's columns: every (variant, `axis` value) of `cells`, variants first, so each variant is its
    own block of columns and no line mixes two scenarios."""
    return sorted({(str(v), float(x)) for v, x in zip(cells[VARIANT], cells[axis], strict=True)})


def _column_title(variant: str, title: str) -> str:
    return title if variant == NO_VARIANT else f"{variant}\n{title}"


def plot_metric_grid(
    cells: pd.DataFrame,
    out_path: Path,
    *,
    shared_zero: pd.DataFrame | None = None,
    colors: Mapping[str, tuple] | None = None,
    level: float = CI_LEVEL,
) -> Path:
    """Write the metric x density grid: mean over seeds per method against penetration, CI shaded.

    `cells` holds `stats.summarize_cells` rows (missing cells as NaN rows are fine).
    With `shared_zero` (one row per density from `stats.pooled_zero_penetration`),
    the 0 % cells of the methods are not drawn; one black marker with its error
    bar stands for all of them, and a dotted line joins it to each method's
    first CAV penetration so the trend from 0 % stays readable. Cells of several
    matrix variants get one block of density columns per variant.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cells = with_variant(cells)
    shared_zero = with_variant(shared_zero) if shared_zero is not None else None
    methods = sorted(cells["method"].unique())
    colors = dict(colors) if colors is not None else method_colors(methods)
    columns = _variant_columns(cells, "density")
    penetrations = sorted(cells["penetration"].unique())
    fig = Figure(figsize=(4.0 * max(len(columns), 1) + 0.5, 0.4 + 2.7 * len(METRICS)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(METRICS), max(len(columns), 1), squeeze=False, sharex=True)
    for col, (variant, density) in enumerate(columns):
        zero = shared_zero[shared_zero[VARIANT] == variant] if shared_zero is not None else None
        for row, (metric, label) in enumerate(METRICS.items()):
            ax = axes[row][col]
            in_density = cells[(cells["density"] == density) & (cells[VARIANT] == variant)]
            for method in methods:
                _draw_method(ax, in_density[in_density["method"] == method], metric, method, colors[method],
                             zero, density)
            if zero is not None:
                _draw_shared_zero(ax, zero[zero["density"] == density], metric)
            _label_grid_cell(ax, row, col, len(METRICS), _column_title(variant, f"density {density:g} veh/h"), label,
                             "CAV penetration (%)")
            ax.set_xticks(penetrations)
            ax.grid(True, alpha=0.3)
    handles, labels = _unique_legend(axes)
    fig.legend(handles, labels, loc="outside upper center", ncols=min(len(labels), 2 * len(columns), 4),
               frameon=False, title=f"mean over seeds, band and bar: {level * 100:g} % CI (Student t)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


def _draw_method(ax, rows: pd.DataFrame, metric: str, method: str, color, shared_zero, density) -> None:
    """One method's line, markers and CI band in one panel; NaN cells leave gaps."""
    rows = rows.sort_values("penetration")
    if shared_zero is not None:
        rows = rows[rows["penetration"] != 0.0]
    x = rows["penetration"].to_numpy(dtype=float)
    mean = rows[f"{metric}_mean"].to_numpy(dtype=float)
    half = rows[f"{metric}_ci_half_width"].to_numpy(dtype=float)
    ax.plot(x, mean, marker="o", color=color, label=method)
    # Every metric is non-negative (a delay at most a step below 0): the band is clipped at 0
    # (the table keeps the plain ± value).
    ax.fill_between(x, np.maximum(mean - half, 0.0), mean + half, color=color, alpha=0.2, linewidth=0)
    gaps = x[~np.isfinite(mean)]
    if gaps.size:  # a missing cell is shown, not just left out: a cross on the x axis
        ax.plot(gaps, np.full(gaps.size, 0.03), linestyle="none", marker="x", markersize=8, color=color,
                transform=ax.get_xaxis_transform(), clip_on=False, label=MISSING_LABEL)
    if shared_zero is None:
        return
    zero = shared_zero[shared_zero["density"] == density]
    finite = np.isfinite(mean)
    if zero.empty or not finite.any():
        return
    first = int(np.argmax(finite))
    ax.plot([0.0, x[first]], [float(zero[f"{metric}_mean"].iloc[0]), mean[first]], linestyle=":",
            color=color, linewidth=1.0)


def _draw_shared_zero(ax, zero: pd.DataFrame, metric: str) -> None:
    if zero.empty or math.isnan(float(zero[f"{metric}_mean"].iloc[0])):
        return
    half = float(zero[f"{metric}_ci_half_width"].iloc[0])
    mean = float(zero[f"{metric}_mean"].iloc[0])
    below = min(half, mean)  # clipped at 0 like the bands
    ax.errorbar([0.0], [mean], yerr=None if math.isnan(half) else [[below], [half]],
                fmt="D", color="black", capsize=4, markersize=7, zorder=5, label=SHARED_ZERO_LABEL)


def _label_grid_cell(ax, row: int, col: int, n_rows: int, column_title: str, row_label: str, x_label: str) -> None:
    """Titles on the top row, the metric on the left column, the x axis on the bottom row of a grid."""
    if row == 0:
        ax.set_title(column_title)
    if col == 0:
        ax.set_ylabel(row_label)
    if row == n_rows - 1:
        ax.set_xlabel(x_label)


def _unique_legend(axes) -> tuple[list, list[str]]:
    """Legend entries of all panels, each label once (a method may be absent in some panels)."""
    seen: dict[str, object] = {}
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    ordered = sorted(seen, key=lambda label: (label == MISSING_LABEL, label == SHARED_ZERO_LABEL, label))
    handles = [seen[label] for label in ordered]
    if MISSING_LABEL in seen:  # the first missing method's colour would suggest the entry is about that method
        from matplotlib.lines import Line2D

        handles[-1] = Line2D([], [], linestyle="none", marker="x", markersize=8, color="grey")
    return handles, ordered


def mean_flows(flows: pd.DataFrame, *, density: float, penetration: float) -> pd.DataFrame:
    """Mean flow over seeds per method, group and interval of one (density, penetration) cell.

    Columns: method, group, begin_s, end_s, flow_vph, n_seeds. Pure; the flow
    plot draws exactly this frame.
    """
    cell = flows[(flows["density"] == density) & (flows["penetration"] == penetration)]
    if cell.empty:
        return pd.DataFrame(columns=["method", "group", "begin_s", "end_s", "flow_vph", "n_seeds"])
    per_seed = cell.groupby(["method", "group", "begin_s", "end_s", "seed"], as_index=False)["flow_vph"].mean()
    return (
        per_seed.groupby(["method", "group", "begin_s", "end_s"], as_index=False)
        .agg(flow_vph=("flow_vph", "mean"), n_seeds=("seed", "nunique"))
        .sort_values(["method", "group", "begin_s"], ignore_index=True)
    )


def plot_flows(
    flows: pd.DataFrame,
    out_path: Path,
    *,
    density: float,
    penetration: float,
    colors: Mapping[str, tuple] | None = None,
    groups: Mapping[str, str] = FLOW_GROUPS,
) -> Path:
    """Write flow (veh/h) over time, one panel per detector group, one line per method (mean over seeds).

    `flows` is the flows table as loaded; a group or method without data at
    this (density, penetration) is left out of its panel, and an empty panel
    says "no data" instead of failing.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    means = mean_flows(flows, density=density, penetration=penetration)
    methods = sorted(means["method"].unique())
    colors = dict(colors) if colors is not None else method_colors(methods)
    hours = bool(len(means)) and float(means["end_s"].max()) >= 2 * 3600.0
    scale, unit = (3600.0, "h") if hours else (60.0, "min")
    fig = Figure(figsize=(4.2 * len(groups) + 0.5, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(groups), squeeze=False)[0]
    for ax, (group, title) in zip(axes, groups.items(), strict=True):
        in_group = means[means["group"] == group]
        for method in methods:
            rows = in_group[in_group["method"] == method]
            if rows.empty:
                continue
            middle = 0.5 * (rows["begin_s"] + rows["end_s"]) / scale
            n = int(rows["n_seeds"].max())
            ax.plot(middle, rows["flow_vph"], color=colors.get(method, "grey"), label=f"{method} (n={n})")
        if in_group.empty:
            ax.text(0.5, 0.5, f"no data for group '{group}'", ha="center", va="center", transform=ax.transAxes,
                    color="grey")
        else:
            ax.legend(fontsize="small", frameon=False)
        ax.set_title(title)
        ax.set_xlabel(f"simulation time ({unit}, interval midpoint)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("flow (veh/h)")
    fig.suptitle(f"Flow over time, density {density:g} veh/h, {penetration:g} % CAV, mean over seeds (n)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


TRUST_GROUPS: dict[str, tuple[str, str]] = {
    "cooperative": ("cooperative humans", "tab:green"),
    "normal": ("normal humans", "tab:blue"),
    "aggressive": ("aggressive humans", "tab:red"),
    "deceptive": ("deceptive humans", "tab:purple"),  # only where a matrix has them: no observations, no line
    "cav": ("CAVs", "tab:grey"),
}
"""Trusted-vehicle groups of the trust plot (true style, for reporting only), with label and colour."""


def mean_trust(trust: pd.DataFrame) -> pd.DataFrame:
    """Observation-weighted mean trust per (method, group, interval), pooled over cells and seeds.

    Returns long rows: method, group, begin_s, end_s, trust, n (observations), n_jobs.
    """
    rows = []
    for group in TRUST_GROUPS:
        mean, count = f"mean_trust_{group}", f"n_trust_{group}"
        if mean not in trust or count not in trust:
            continue
        part = trust[["method", "job_id", "begin_s", "end_s", mean, count]].copy()
        part = part[(part[count] > 0) & np.isfinite(part[mean])]
        part["weighted"] = part[mean] * part[count]
        agg = part.groupby(["method", "begin_s", "end_s"], as_index=False).agg(
            weighted=("weighted", "sum"), n=(count, "sum"), n_jobs=("job_id", "nunique"))
        agg["trust"] = agg["weighted"] / agg["n"]
        agg["group"] = group
        rows.append(agg.drop(columns="weighted"))
    if not rows:
        return pd.DataFrame(columns=["method", "group", "begin_s", "end_s", "trust", "n", "n_jobs"])
    return pd.concat(rows, ignore_index=True).sort_values(["method", "group", "begin_s"], ignore_index=True)


def _panel_grid(n_panels: int, max_cols: int, panel_in: tuple[float, float], margin_in: tuple[float, float]):
    """A constrained figure of `n_panels` panels, at most `max_cols` to a row, each `panel_in` (w, h) inches plus
    `margin_in` for the whole figure; the unused cells of the last row are hidden. Returns (figure, the panels'
    axes in reading order, the grid of rows) — the rows for labels along the left edge and for a colour bar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ncols = min(n_panels, max_cols)
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(panel_in[0] * ncols + margin_in[0], panel_in[1] * nrows + margin_in[1]), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.subplots(nrows, ncols, squeeze=False, sharey=True)
    cells = [ax for row in grid for ax in row]
    for ax in cells[n_panels:]:
        ax.set_visible(False)
    return fig, cells[:n_panels], grid


def plot_trust(trust: pd.DataFrame, out_path: Path, *, tau: float = 0.4, window: int = TRUST_SMOOTHING) -> Path:
    """Write trust over time towards cooperative, normal and aggressive humans and CAVs, one panel per method.

    Dots are the mean T_ij right after every δ observation of a neighbour of that group in one
    interval, pooled over penetrations, densities and seeds; the line is their observation-weighted
    moving average over `window` intervals; the dashed line is τ (Eq 19). A method without trust data
    gets a "no data" panel instead of failing.
    """
    means = mean_trust(trust)
    methods = sorted(trust["method"].unique()) if "method" in trust else []
    methods = methods or ["(none)"]
    hours = bool(len(means)) and float(means["end_s"].max()) >= 2 * 3600.0
    scale, unit = (3600.0, "h") if hours else (60.0, "min")
    fig, panels, axes = _panel_grid(len(methods), 4, (4.2, 3.4), (0.5, 0.6))
    for ax, method in zip(panels, methods, strict=True):
        mine = means[means["method"] == method]
        for group, (label, color) in TRUST_GROUPS.items():
            rows = mine[mine["group"] == group]
            if rows.empty:
                continue
            rows = rows.sort_values("begin_s")
            middle = 0.5 * (rows["begin_s"] + rows["end_s"]) / scale
            overall = float((rows["trust"] * rows["n"]).sum() / rows["n"].sum())
            smooth = rolling_weighted_mean(rows["trust"].to_numpy(), rows["n"].to_numpy(), window)
            ax.plot(middle, rows["trust"], color=color, marker=".", linestyle="none", alpha=0.3)
            ax.plot(middle, smooth, color=color, label=f"{label} (mean {overall:.2f})")
        ax.axhline(tau, color="black", linestyle="--", linewidth=1.0, label=f"τ = {tau:g}")
        if mine.empty:
            ax.text(0.5, 0.5, "no trust data", ha="center", va="center", transform=ax.transAxes, color="grey")
        ax.set_title(method)
        ax.set_ylim(0.0, 1.0)
        ax.set_xlabel(f"simulation time ({unit}, interval midpoint)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", frameon=False, loc="lower left")
    for row in axes:
        row[0].set_ylabel("mean trust T_ij of CAVs towards ...")
    fig.suptitle("Trust over time by the trusted vehicle's true driving style (pooled over cells and seeds)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


DEMAND_GROUPS: dict[str, str] = {"upstream": "mainline (upstream detectors)", "ramp": "ramp"}
"""Detector groups of the demand-profile figure (paper Figure 6), with their legend labels."""


def _time_axis(end_s: float) -> tuple[float, str]:
    return (3600.0, "h") if end_s >= 2 * 3600.0 else (60.0, "min")


def plot_demand(flows: pd.DataFrame, out_path: Path, *, density: float) -> Path:
    """Figure 6 style: measured mainline (upstream) and ramp inflow over time at `density`, mean over runs.

    Demand does not depend on the method or the penetration, so every run at this density is pooled;
    the line is the mean over runs per interval, the band the 90 % CI over seeds.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from trustmarl_cli.report.stats import ci_half_width

    cell = flows[(flows["density"] == density) & flows["group"].isin(list(DEMAND_GROUPS))]
    per_seed = cell.groupby(["group", "begin_s", "end_s", "seed"], as_index=False)["flow_vph"].mean()
    scale, unit = _time_axis(float(per_seed["end_s"].max()) if len(per_seed) else 0.0)
    fig = Figure(figsize=(7.5, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for group, label in DEMAND_GROUPS.items():
        rows = per_seed[per_seed["group"] == group]
        if rows.empty:
            continue
        agg = rows.groupby(["begin_s", "end_s"])["flow_vph"].agg(["mean", ci_half_width]).reset_index()
        middle = 0.5 * (agg["begin_s"] + agg["end_s"]) / scale
        half = agg["ci_half_width"].fillna(0.0)
        line = ax.plot(middle, agg["mean"], label=label)[0]
        ax.fill_between(middle, agg["mean"] - half, agg["mean"] + half, color=line.get_color(), alpha=0.2,
                        linewidth=0)
    ax.set_xlabel(f"simulation time ({unit}, interval midpoint)")
    ax.set_ylabel("flow (veh/h)")
    ax.grid(True, alpha=0.3)
    ax.legend(frameon=False)
    ax.set_title(f"Demand profile as measured, density {density:g} veh/h (all runs pooled; band: 90 % CI)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


def plot_training(curves: pd.DataFrame, out_path: Path, *, stage_starts: Mapping[str, float] | None = None,
                  level: float = CI_LEVEL, ylabel: str = "episodic reward") -> Path:
    """Figure 4 style: episodic reward against environment steps, one line per (algorithm, method), CI shaded.

    `curves` holds `stats.training_curves` rows. `stage_starts` (curriculum stage -> first env step)
    draws a dotted vertical line per stage and, with two stages or more, a second panel of the last stage alone
    on its own reward scale: the first stages' low returns would otherwise hide how the lines end.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    stage_starts = dict(stage_starts or {})
    last_stage = max(stage_starts.items(), key=lambda item: item[1]) if len(stage_starts) > 1 else None
    zoomed = last_stage is not None and bool((curves["env_steps"] >= last_stage[1]).any())
    fig = Figure(figsize=(12.0 if zoomed else 8.0, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, width_ratios=(2, 1)) if zoomed else [fig.subplots()]
    lines = curves.groupby(["algorithm", "method"], sort=True)
    algorithms_with_one_method = curves.groupby("algorithm")["method"].nunique() == 1
    for (algorithm, method), rows in lines:
        label = algorithm if algorithms_with_one_method.get(algorithm, False) else f"{algorithm} ({method})"
        n = int(rows["n_seeds"].max())
        for k, ax in enumerate(axes):
            shown = rows if k == 0 else rows[rows["env_steps"] >= last_stage[1]]
            half = shown["ci_half_width"].fillna(0.0)
            line = ax.plot(shown["env_steps"], shown["mean"], label=f"{label} (n={n})")[0]
            ax.fill_between(shown["env_steps"], shown["mean"] - half, shown["mean"] + half,
                            color=line.get_color(), alpha=0.2, linewidth=0)
    ax = axes[0]
    for stage, start in stage_starts.items():
        ax.axvline(start, color="grey", linestyle=":", linewidth=1.0)
        ax.text(start, 1.0, f" {stage}", transform=ax.get_xaxis_transform(), fontsize="x-small", color="grey",
                va="top", rotation=90)
    for ax in axes:
        ax.set_xlabel("environment steps")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[0].legend(frameon=False, fontsize="small", title=f"mean over training seeds, band: {level * 100:g} % CI")
    if zoomed:
        from matplotlib.ticker import MaxNLocator

        axes[1].set_title(f"stage {last_stage[0]} alone (own scale)", fontsize="medium")
        axes[1].xaxis.set_major_locator(MaxNLocator(4))
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


def plot_capacity(cells: pd.DataFrame, metrics: Mapping[str, str], out_path: Path, *,
                  colors: Mapping[str, tuple] | None = None, level: float = CI_LEVEL) -> Path:
    """Capacity curves: each metric (rows) against demand, one column per CAV penetration, one line per method.

    `cells` holds `stats.summarize_cells` rows over `metrics`; mean over seeds, CI shaded. Cells of several
    matrix variants get one block of penetration columns per variant.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cells = with_variant(cells)
    methods = sorted(cells["method"].unique())
    colors = dict(colors) if colors is not None else method_colors(methods)
    columns = _variant_columns(cells, "penetration")
    fig = Figure(figsize=(3.8 * len(columns) + 0.5, 0.6 + 2.6 * len(metrics)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(metrics), len(columns), squeeze=False, sharex=True)
    for col, (variant, penetration) in enumerate(columns):
        in_column = cells[(cells["penetration"] == penetration) & (cells[VARIANT] == variant)]
        for row, (metric, label) in enumerate(metrics.items()):
            ax = axes[row][col]
            for method in methods:
                rows = in_column[in_column["method"] == method]
                rows = rows.sort_values("density")
                mean = rows[f"{metric}_mean"].to_numpy(dtype=float)
                half = np.nan_to_num(rows[f"{metric}_ci_half_width"].to_numpy(dtype=float))
                x = rows["density"].to_numpy(dtype=float)
                ax.plot(x, mean, marker="o", color=colors.get(method, "grey"), label=method)
                # every capacity metric is non-negative: the band is clipped at 0 like the grid's
                ax.fill_between(x, np.maximum(mean - half, 0.0), mean + half, color=colors.get(method, "grey"),
                                alpha=0.2, linewidth=0)
            _label_grid_cell(ax, row, col, len(metrics), _column_title(variant, f"{penetration:g} % CAV"), label,
                             "demand (veh/h)")
            ax.grid(True, alpha=0.3)
    handles, labels = _unique_legend(axes)
    fig.legend(handles, labels, loc="outside upper center", ncols=min(len(labels), 4), frameon=False,
               title=f"mean over seeds, band: {level * 100:g} % CI (Student t)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


def timespace_grid(rows: pd.DataFrame, lanes: Sequence[int] = (1, 2)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time edges, x edges, speed[time, x]) of one job's timespace rows, the given lanes pooled by samples.

    Bins without a sample are NaN. Pure: the time-space plot draws exactly this.
    """
    rows = rows[rows["lane"].isin(list(lanes))]
    if rows.empty:
        return np.zeros(0), np.zeros(0), np.zeros((0, 0))
    weighted = rows.assign(w=rows["mean_speed_mps"] * rows["n_samples"])
    agg = weighted.groupby(["begin_s", "end_s", "x_start_m", "x_end_m"], as_index=False)[["w", "n_samples"]].sum()
    t_starts = np.sort(rows["begin_s"].unique())
    resolution = float(np.min(rows["end_s"] - rows["begin_s"]))
    n_t = int(round((t_starts[-1] - t_starts[0]) / resolution)) + 1
    t_edges = t_starts[0] + resolution * np.arange(n_t + 1)
    x_starts = np.sort(rows["x_start_m"].unique())
    bin_m = float(np.max(rows["x_end_m"] - rows["x_start_m"]))
    n_x = int(round((x_starts[-1] - x_starts[0]) / bin_m)) + 1
    x_edges = x_starts[0] + bin_m * np.arange(n_x + 1)
    speed = np.full((t_edges.size - 1, n_x), np.nan)
    ti = np.round((agg["begin_s"].to_numpy() - t_edges[0]) / resolution).astype(int)
    xi = np.round((agg["x_start_m"].to_numpy() - x_edges[0]) / bin_m).astype(int)
    speed[ti, xi] = agg["w"].to_numpy() / agg["n_samples"].to_numpy()
    return t_edges, x_edges, speed


def plot_timespace(timespace: pd.DataFrame, jobs: Mapping[str, tuple[str, int]], out_path: Path, *,
                   marks_m: Sequence[float] = ()) -> Path:
    """Time-space diagram: mean speed over time (x axis) and corridor position (y axis), one panel per method.

    `jobs` maps each method to (job_id, seed) of the run it shows. Mainline lanes pooled; `marks_m`
    draws dashed lines at positions (the acceleration lane's start and end).
    """
    methods = sorted(jobs)
    vmax = float(np.nanmax(timespace["mean_speed_mps"])) if len(timespace) else 1.0
    fig, panels, axes = _panel_grid(len(methods), 2, (6.0, 3.6), (1.0, 0.4))
    mesh = None
    for ax, method in zip(panels, methods, strict=True):
        job_id, seed = jobs[method]
        t_edges, x_edges, speed = timespace_grid(timespace[timespace["job_id"] == job_id])
        if speed.size:
            scale, unit = _time_axis(float(t_edges[-1]))
            mesh = ax.pcolormesh(t_edges / scale, x_edges, speed.T, cmap="RdYlGn", vmin=0.0, vmax=vmax,
                                 shading="flat")
            ax.set_xlabel(f"simulation time ({unit})")
        else:
            ax.text(0.5, 0.5, "no mainline samples", ha="center", va="center", transform=ax.transAxes, color="grey")
        for mark in marks_m:
            ax.axhline(mark, color="black", linestyle="--", linewidth=0.8)
        ax.set_title(f"{method}, seed {seed}")
        ax.set_ylabel("corridor position (m)")
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, label="mean speed (m/s), mainline lanes")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


def plot_trust_since_switch(curves: pd.DataFrame, out_path: Path, *, tau: float = 0.4) -> Path:
    """Mean trust towards deceptive drivers against the time since their switch: `stats.trust_since_switch_curves`
    rows, one panel per controller (a matrix alias such as `trust-marl-robust` beside its method), one line per
    (variant, method, trust update). Eq 17 (ewma) solid, any other update dashed; each variant and method has its
    own colour. The dashed black line is τ, the dotted one the switch."""
    from matplotlib import colormaps

    curves = with_variant(curves)
    controllers = sorted(curves["controller"].unique()) or ["(none)"]
    lines = sorted({(v, m) for v, m in zip(curves[VARIANT], curves["method"], strict=True)})
    palette = colormaps["tab10"]
    fig, panels, axes = _panel_grid(len(controllers), 3, (4.6, 3.4), (0.5, 0.8))
    for ax, controller in zip(panels, controllers, strict=True):
        mine = curves[curves["controller"] == controller]
        for (variant, method, update), rows in mine.groupby([VARIANT, "method", "trust_update"], sort=True):
            rows = rows.sort_values("since_switch_begin_s")
            middle = 0.5 * (rows["since_switch_begin_s"] + rows["since_switch_end_s"])
            parts = [] if variant == NO_VARIANT else [variant]
            parts += [] if method == controller else [method]
            if "update=" not in variant:  # a sweep over trust.update names it in the label already
                parts.append(update if update != "ewma" else "ewma (Eq 17)")
            n = int(rows["n_observations"].sum())
            ax.plot(middle, rows["mean_trust"], marker=".", color=palette(lines.index((variant, method)) % 10),
                    linestyle="-" if update == "ewma" else "--", label=f"{': '.join(parts)} (n={n})")
        ax.axhline(tau, color="black", linestyle="--", linewidth=1.0)
        ax.axvline(0.0, color="grey", linestyle=":", linewidth=1.0)
        ax.set_title(controller)
        ax.set_ylim(0.0, 1.0)
        ax.set_xlabel("time since the driver's switch (s, bin midpoint)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", frameon=False, loc="lower left")
    for row in axes:
        row[0].set_ylabel("mean trust T_ij towards deceptive drivers")
    fig.suptitle(f"Trust towards deceptive drivers around their switch (dashed black: τ = {tau:g}; pooled over "
                 "cells and seeds)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


def plot_sensitivity(cells: pd.DataFrame, metrics: Mapping[str, str], out_path: Path, *,
                     level: float = CI_LEVEL) -> Path:
    """Each metric (rows) against α̂, one line per τ (or against τ when only τ varies), one column per (sweep
    base, method, penetration, density): `stats.sensitivity_cells` rows, mean over seeds with its CI as error
    bars."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = sorted({(str(b), str(m), float(p), float(d)) for b, m, p, d in
                     zip(cells["base"], cells["method"], cells["penetration"], cells["density"], strict=True)})
    along_alpha = cells["alpha_hat"].nunique() >= 2
    x_name, line_name = ("alpha_hat", "tau") if along_alpha else ("tau", "alpha_hat")
    x_label, line_label = ("α̂", "τ") if along_alpha else ("τ", "α̂")
    lines = sorted(cells[line_name].unique())
    palette = colormaps["viridis"]
    xs = cells[x_name].to_numpy(dtype=float)
    dodge = 0.01 * (float(np.nanmax(xs) - np.nanmin(xs)) if xs.size else 0.0)  # lines side by side, bars apart
    fig = Figure(figsize=(3.6 * max(len(panels), 1) + 0.5, 0.8 + 2.5 * len(metrics)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(metrics), max(len(panels), 1), squeeze=False, sharex=True)
    for col, (base, method, penetration, density) in enumerate(panels):
        panel = cells[(cells["base"] == base) & (cells["method"] == method) & (cells["penetration"] == penetration)
                      & (cells["density"] == density)]
        for row, (metric, label) in enumerate(metrics.items()):
            ax = axes[row][col]
            for k, value in enumerate(lines):
                rows = panel[panel[line_name] == value].sort_values(x_name)
                if rows.empty:
                    continue
                color = palette(0.85 * k / max(len(lines) - 1, 1))  # viridis' far end is too pale on white
                ax.errorbar(rows[x_name] + dodge * (k - (len(lines) - 1) / 2), rows[f"{metric}_mean"],
                            yerr=np.nan_to_num(rows[f"{metric}_ci_half_width"].to_numpy(dtype=float)),
                            marker="o", capsize=3, color=color, label=f"{line_label} = {value:g}")
            title = f"{base + chr(10) if base else ''}{method}, {penetration:g} % CAV, {density:g} veh/h"
            _label_grid_cell(ax, row, col, len(metrics), title, label, x_label)
            ax.grid(True, alpha=0.3)
    handles, labels = _unique_legend(axes)
    fig.legend(handles, labels, loc="outside upper center", ncols=min(max(len(labels), 1), 5), frameon=False,
               title=f"mean over seeds, error bars: {level * 100:g} % CI (Student t)")
    out_path = Path(out_path)
    fig.savefig(out_path, dpi=110)
    return out_path


__all__ = [
    "DEMAND_GROUPS",
    "FLOW_GROUPS",
    "TRUST_GROUPS",
    "MISSING_LABEL",
    "SHARED_ZERO_LABEL",
    "mean_flows",
    "mean_trust",
    "method_colors",
    "plot_capacity",
    "plot_demand",
    "plot_flows",
    "plot_metric_grid",
    "plot_sensitivity",
    "plot_timespace",
    "plot_training",
    "plot_trust",
    "plot_trust_since_switch",
    "timespace_grid",
]
