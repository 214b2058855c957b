"""Per-cell statistics over seeds: mean, number of seeds, Student-t confidence interval.

A cell is one (variant, method, penetration, density) combination; its seeds are the
independent replications (Section 5.1: ten seeds, Section 5.2: 90 % intervals).
The interval is `mean +- t_{(1+level)/2, n-1} * s / sqrt(n)` with the sample
standard deviation `s`: with 10 seeds or fewer the normal quantile would make
the interval too narrow (1.645 against 1.833 at n = 10). A single seed has no
spread estimate, so its half-width is NaN rather than zero.

The quantile is computed here, from the closed-form Student-t distribution for
integer degrees of freedom, because the project does not depend on scipy.

Everything here is a pure function of DataFrames; nothing reads or writes files.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

CI_LEVEL = 0.90
"""Confidence level of every interval in the report (the paper's 90 %)."""

JERK_METRIC = "mean_merge_zone_rms_jerk_mps3"
"""The jerk reading of Figure 5's jerk row (docs/decisions/report.md, 'Which jerk reading Figure 5 shows')."""
JERK_READING = (
    "RMS jerk inside the merge zone (100 m before the acceleration lane to the end of the exit stretch), "
    "per vehicle from its 0.1 s acceleration samples, averaged over vehicles"
)
"""How the report names that reading."""

METRICS: dict[str, str] = {
    "collision_rate_pct": "Collision rate (%)",
    "mean_travel_time_s": "Mean travel time (s)",
    JERK_METRIC: "Merge-zone RMS jerk (m/s³)",
    "mean_delay_s": "Mean delay (s)",
}
"""Episode metrics of the grid, in row order, with their axis labels: Figure 5's three rows, then delay."""

VARIANT = "variant"
NO_VARIANT = ""
"""The variant of a job of a matrix without `variants:` or `sweep:` (its files have no `variant=` folder)."""
CELL_KEYS = [VARIANT, "method", "penetration", "density"]
ALL_METHODS = "all methods"
"""Method label of the pooled 0 % penetration cells (no CAVs, so one traffic)."""


def with_variant(frame: pd.DataFrame) -> pd.DataFrame:
    """`frame` with a string `variant` column: NO_VARIANT where a row has none (or the frame lacks the column)."""
    if VARIANT not in frame.columns:
        return frame.assign(**{VARIANT: NO_VARIANT})
    return frame.assign(**{VARIANT: frame[VARIANT].fillna(NO_VARIANT).astype(str)})


def has_variants(frame: pd.DataFrame) -> bool:
    """Whether any row belongs to a matrix variant (the report then shows the variant beside every cell)."""
    return VARIANT in frame.columns and bool((with_variant(frame)[VARIANT] != NO_VARIANT).any())


def t_quantile(q: float, df: int) -> float:
    """The `q` quantile (0.5 < q < 1) of Student's t with integer `df` >= 1 degrees of freedom."""
    if not 0.5 < q < 1.0:
        raise ValueError(f"q must lie in (0.5, 1), got {q}")
    if df < 1 or int(df) != df:
        raise ValueError(f"df must be a positive integer, got {df}")
    target = 2.0 * q - 1.0  # P(|T| <= t)
    low, high = 0.0, 1.0
    while _t_central_probability(high, int(df)) < target:
        high *= 2.0
    for _ in range(200):
        mid = 0.5 * (low + high)
        if _t_central_probability(mid, int(df)) < target:
            low = mid
        else:
            high = mid
        if high - low <= 1e-12 * high:
            break
    return 0.5 * (low + high)


def _t_central_probability(t: float, df: int) -> float:
    """P(|T| <= t) for Student's t with integer df (Abramowitz and Stegun 26.7.3 and 26.7.4)."""
    theta = math.atan(t / math.sqrt(df))
    sin, cos2 = math.sin(theta), math.cos(theta) ** 2
    if df == 1:
        return 2.0 * theta / math.pi
    if df % 2 == 0:
        term, total = 1.0, 1.0
        for k in range(1, df // 2):
            term *= cos2 * (2 * k - 1) / (2 * k)
            total += term
        return sin * total
    term, total = 1.0, 1.0
    for k in range(1, (df - 1) // 2):
        term *= cos2 * (2 * k) / (2 * k + 1)
        total += term
    return 2.0 / math.pi * (theta + sin * math.cos(theta) * total)


def ci_half_width(values: Iterable[float], level: float = CI_LEVEL) -> float:
    """Half-width of the Student-t `level` interval of the mean of `values` (NaNs dropped).

    NaN for fewer than two values: one seed says nothing about the spread.
    """
    data = np.asarray(list(values), dtype=float)
    data = data[~np.isnan(data)]
    if data.size < 2:
        return math.nan
    std_error = float(np.std(data, ddof=1)) / math.sqrt(data.size)
    return t_quantile(0.5 + level / 2.0, data.size - 1) * std_error


def summarize_cells(
    episodes: pd.DataFrame, metrics: Sequence[str] = tuple(METRICS), level: float = CI_LEVEL
) -> pd.DataFrame:
    """One row per observed cell: `n_seeds`, and `<metric>_mean`, `<metric>_ci_half_width`, `<metric>_n`.

    Seeds, not rows, are the replications: if a seed has several episodes in a
    cell (two job ids, e.g. after a code change) they are averaged first, so
    such a seed is not counted twice. `<metric>_n` counts the seeds with a
    value for that metric (a metric can be NaN, e.g. no merges).
    """
    columns = ["n_seeds"] + [f"{m}_{s}" for m in metrics for s in ("mean", "ci_half_width", "n")]
    if episodes.empty:
        return pd.DataFrame(columns=CELL_KEYS + columns)
    episodes = with_variant(episodes)
    return pd.DataFrame(seed_summary_rows(episodes, CELL_KEYS, metrics, level), columns=CELL_KEYS + columns)


def seed_summary_rows(frame: pd.DataFrame, keys: Sequence[str], metrics: Sequence[str], level: float) -> list[dict]:
    """Per group of `keys`: n_seeds and, per metric, the mean, CI half-width and count over seeds, each seed's
    episodes averaged first (so a seed counts once)."""
    per_seed = frame.groupby([*keys, "seed"], as_index=False)[list(metrics)].mean()
    rows = []
    for key, group in per_seed.groupby(list(keys), sort=True):
        row = {**dict(zip(keys, key, strict=True)), "n_seeds": len(group)}
        for metric in metrics:
            values = group[metric].dropna()
            row[f"{metric}_mean"] = float(values.mean()) if len(values) else math.nan
            row[f"{metric}_ci_half_width"] = ci_half_width(values, level)
            row[f"{metric}_n"] = len(values)
        rows.append(row)
    return rows


def complete_cells(
    cells: pd.DataFrame,
    methods: Sequence[str],
    penetrations: Sequence[float],
    densities: Sequence[float],
    variants: Sequence[str] | None = None,
) -> pd.DataFrame:
    """`cells` over the full cross product of the axes; absent cells get n_seeds 0 and NaN values.

    The added `missing` column is True for those, so a table or plot can show
    a gap as a gap instead of silently dropping the combination. `variants`
    defaults to those of `cells`.
    """
    cells = with_variant(cells)
    if variants is None:
        variants = sorted(cells[VARIANT].unique()) or [NO_VARIANT]
    grid = pd.MultiIndex.from_product(
        [list(variants), list(methods), [float(p) for p in penetrations], [float(d) for d in densities]],
        names=CELL_KEYS,
    )
    indexed = cells.set_index(CELL_KEYS)
    full = indexed.reindex(grid).reset_index()
    full["n_seeds"] = full["n_seeds"].fillna(0).astype(int)
    full.insert(full.columns.get_loc("n_seeds") + 1, "missing", ~grid.isin(indexed.index))
    for column in [c for c in full.columns if c.endswith("_n")]:
        full[column] = full[column].fillna(0).astype(int)
    return full


def zero_penetration_differs(
    episodes: pd.DataFrame, metrics: Sequence[str] = tuple(METRICS), rtol: float = 1e-6
) -> bool:
    """Whether methods disagree at 0 % penetration on a seed and density they share.

    With no CAVs every method drives the same traffic for a given seed, so the
    values must agree; if they do not, the difference is a finding (a controller
    or seeding bug) and the report must show it rather than pool it away.
    Seeds that only one method ran give no evidence either way.
    """
    zero = with_variant(episodes[episodes["penetration"] == 0.0])
    if zero.empty:
        return False
    per_seed = zero.groupby([VARIANT, "method", "density", "seed"], as_index=False)[list(metrics)].mean()
    for _, group in per_seed.groupby([VARIANT, "density", "seed"]):
        if len(group) < 2:
            continue
        for metric in metrics:
            values = group[metric].to_numpy(dtype=float)
            if not np.all(np.isclose(values, values[0], rtol=rtol, atol=1e-12, equal_nan=True)):
                return True
    return False


def pooled_zero_penetration(
    episodes: pd.DataFrame, metrics: Sequence[str] = tuple(METRICS), level: float = CI_LEVEL
) -> pd.DataFrame:
    """Cells at 0 % penetration with all methods pooled, one row per variant and density, method `ALL_METHODS`.

    Pooling averages the (identical) per-seed values of the methods, and a seed
    run by only one method still counts, so the shared point uses every seed.
    """
    zero = episodes[episodes["penetration"] == 0.0]
    return summarize_cells(zero.assign(method=ALL_METHODS), metrics, level)



def rolling_weighted_mean(values, weights, window: int) -> np.ndarray:
    """Centred moving average of `values` over `window` neighbours, each weighted by `weights`.

    Used for the trust plot, where an interval holds only a handful of δ
    observations: a window pools them so the trend by style is readable.
    NaN values (or zero weight) do not count; a window with no weight is NaN.
    """
    values = np.asarray(values, dtype=float)
    weights = np.where(np.isnan(values), 0.0, np.asarray(weights, dtype=float))
    kernel = np.ones(max(int(window), 1))
    start = (kernel.size - 1) // 2  # "full" then slice: "same" would return the kernel's length when longer

    def centred_sum(series: np.ndarray) -> np.ndarray:
        return np.convolve(series, kernel, mode="full")[start:start + series.size]

    weighted = centred_sum(np.nan_to_num(values) * weights)
    total = centred_sum(weights)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, weighted / total, np.nan)


BASELINE_METHOD = "rule-based"
"""Table 3's reference: reductions are relative to the rule-based baseline [56]."""


def reductions_vs_baseline(
    episodes: pd.DataFrame, *, density: float, baseline: str = BASELINE_METHOD,
    metrics: Sequence[str] = tuple(METRICS), level: float = CI_LEVEL,
) -> pd.DataFrame:
    """Table 3 style: per method, % reduction of each metric relative to `baseline` at `density`.

    Runs are paired: for every CAV penetration > 0 and seed where both the
    method and the baseline ran, reduction = 100 (baseline - method) / baseline
    (positive: the method is better); the table gives the mean over those
    pairs and its CI half-width. The common random numbers of the demand plan
    make the pairs share arrivals and drivers. A pair whose baseline value is 0
    or NaN has no reduction (it would divide by zero). Each variant is its own
    table (one row per variant and method): pairs never cross variants.
    """
    columns = [VARIANT, "method", "n_pairs"] + [f"{m}_{s}" for m in metrics
                                                for s in ("reduction_pct", "ci_half_width")]
    at_density = with_variant(episodes[(episodes["density"] == density) & (episodes["penetration"] > 0)])
    keys = [VARIANT, "penetration", "seed"]
    per_seed = at_density.groupby(["method", *keys], as_index=False)[list(metrics)].mean()
    base = per_seed[per_seed["method"] == baseline].drop(columns="method")
    rows = []
    for (variant, method), mine in per_seed[per_seed["method"] != baseline].groupby([VARIANT, "method"], sort=True):
        paired = mine.merge(base, on=keys, suffixes=("", "_base"))
        row = {VARIANT: variant, "method": method, "n_pairs": len(paired)}
        for metric in metrics:
            reference = paired[f"{metric}_base"].where(paired[f"{metric}_base"] != 0)
            reduction = (100.0 * (reference - paired[metric]) / reference).dropna()
            row[f"{metric}_reduction_pct"] = float(reduction.mean()) if len(reduction) else math.nan
            row[f"{metric}_ci_half_width"] = ci_half_width(reduction, level)
        rows.append(row)
    return pd.DataFrame(rows, columns=columns)


def reduction_table(
    episodes: pd.DataFrame, *, density: float, baseline: str = BASELINE_METHOD,
    metrics: Sequence[str] = tuple(METRICS), level: float = CI_LEVEL,
) -> pd.DataFrame:
    """Table 3 with both readings: `reductions_vs_baseline` plus each side's absolute values over the same pairs.

    Adds, per metric, `<metric>_abs_mean` and `<metric>_abs_ci_half_width` (the method's own values
    over its paired runs, CI over pairs) and `<metric>_base_mean` (the baseline's over the same pairs),
    so a reader can see the absolute rates behind every reduction (docs/decisions/report.md).
    """
    table = reductions_vs_baseline(episodes, density=density, baseline=baseline, metrics=metrics, level=level)
    at_density = with_variant(episodes[(episodes["density"] == density) & (episodes["penetration"] > 0)])
    keys = [VARIANT, "penetration", "seed"]
    per_seed = at_density.groupby(["method", *keys], as_index=False)[list(metrics)].mean()
    base = per_seed[per_seed["method"] == baseline].drop(columns="method")
    extra = []
    for variant, method in zip(table[VARIANT], table["method"], strict=True):
        mine = per_seed[(per_seed["method"] == method) & (per_seed[VARIANT] == variant)]
        paired = mine.merge(base, on=keys, suffixes=("", "_base"))
        row: dict[str, object] = {VARIANT: variant, "method": method}
        for metric in metrics:
            values = paired[metric].dropna()
            row[f"{metric}_abs_mean"] = float(values.mean()) if len(values) else math.nan
            row[f"{metric}_abs_ci_half_width"] = ci_half_width(values, level)
            reference = paired[f"{metric}_base"].dropna()
            row[f"{metric}_base_mean"] = float(reference.mean()) if len(reference) else math.nan
        extra.append(row)
    if not extra:
        return table
    return table.merge(pd.DataFrame(extra), on=[VARIANT, "method"], how="left")


PAIRED_METRICS: dict[str, str] = {**METRICS, "mainline_throughput_vph": "Mainline throughput (veh/h)"}
"""Metrics of the paired comparisons: Figure 5's rows, delay, and throughput."""


def paired_differences(
    episodes: pd.DataFrame, *, baseline: str = BASELINE_METHOD,
    metrics: Sequence[str] = tuple(PAIRED_METRICS), level: float = CI_LEVEL,
) -> pd.DataFrame:
    """Method minus `baseline`, seed by seed in the same cell: mean difference, CI, whether it excludes 0.

    One row per (variant, method, penetration, density, metric) with at least one shared seed, CAV
    penetrations above 0 only (at 0 % every method drives the same traffic). Columns: n_pairs,
    mean_diff, ci_half_width, ci_low, ci_high, excludes_zero (False when the CI is undefined),
    method_mean, baseline_mean. Seeds with several episodes are averaged first.
    """
    columns = [*CELL_KEYS, "metric", "n_pairs", "mean_diff", "ci_half_width", "ci_low", "ci_high",
               "excludes_zero", "method_mean", "baseline_mean"]
    present = [m for m in metrics if m in episodes.columns]
    cav = with_variant(episodes[episodes["penetration"] > 0])
    if cav.empty or not present:
        return pd.DataFrame(columns=columns)
    per_seed = cav.groupby([*CELL_KEYS, "seed"], as_index=False)[present].mean()
    base = per_seed[per_seed["method"] == baseline].drop(columns="method")
    keys = [VARIANT, "penetration", "density", "seed"]
    rows = []
    for (variant, method, penetration, density), mine in per_seed[per_seed["method"] != baseline].groupby(CELL_KEYS):
        paired = mine.merge(base, on=keys, suffixes=("", "_base"))
        if paired.empty:
            continue
        for metric in present:
            both = paired[[metric, f"{metric}_base"]].dropna()
            diff = both[metric] - both[f"{metric}_base"]
            mean = float(diff.mean()) if len(diff) else math.nan
            half = ci_half_width(diff, level)
            rows.append({
                VARIANT: variant, "method": method, "penetration": penetration, "density": density, "metric": metric,
                "n_pairs": len(diff), "mean_diff": mean, "ci_half_width": half,
                "ci_low": mean - half, "ci_high": mean + half,
                "excludes_zero": bool(np.isfinite(half) and (mean - half > 0 or mean + half < 0)),
                "method_mean": float(both[metric].mean()) if len(both) else math.nan,
                "baseline_mean": float(both[f"{metric}_base"].mean()) if len(both) else math.nan,
            })
    return pd.DataFrame(rows, columns=columns)


CONFLICT_RATE = "conflict_rate_pct"
CAPACITY_METRICS: dict[str, str] = {
    "mainline_throughput_vph": "Mainline throughput (veh/h)",
    "mean_delay_s": "Mean delay (s)",
    CONFLICT_RATE: "Conflict rate (% of merges)",
}
"""Rows of the capacity curves; the conflict rate is 100 n_conflicts / n_merges per episode."""


def with_conflict_rate(episodes: pd.DataFrame) -> pd.DataFrame:
    """`episodes` plus `conflict_rate_pct` = 100 n_conflicts / n_merges (NaN without merges)."""
    merges = episodes["n_merges"].astype(float)
    rate = 100.0 * episodes["n_conflicts"].astype(float) / merges.where(merges > 0)
    return episodes.assign(**{CONFLICT_RATE: rate})


RECOVERY_TIME = "recovery_time_s"
RECOVERY_STATUS = "recovery_status"
RECOVERED, NO_DROP, BEYOND_HORIZON = "recovered", "no drop", "> horizon"


def recovery_summary(episodes: pd.DataFrame, level: float = CI_LEVEL) -> pd.DataFrame:
    """Table 4: per (variant, method, penetration, density), the recovery times over seeds and how many runs did not recover.

    Reads `recovery_status` ("recovered", "no drop", "> horizon", "no data"; null or "" without a
    penetration schedule) and `recovery_time_s`
    (NaN unless recovered). Empty when the columns are absent or every status is null. `per_seed`
    lists each seed's value, "> horizon" and "no drop" as words, never as numbers; the mean and
    CI, median and range are over recovered seeds only, so they are given with the counts of the others.
    """
    columns = [*CELL_KEYS, "n_seeds", "n_recovered", "n_no_drop", "n_beyond_horizon", "recovery_mean_s",
               "recovery_ci_half_width", "recovery_median_s", "recovery_min_s", "recovery_max_s", "per_seed"]
    if RECOVERY_STATUS not in episodes.columns or RECOVERY_TIME not in episodes.columns:
        return pd.DataFrame(columns=columns)
    # "" marks a job without a penetration schedule (metrics/recovery.py): no measurement at all.
    episodes = with_variant(episodes)
    measured = episodes[episodes[RECOVERY_STATUS].notna() & (episodes[RECOVERY_STATUS].astype(str) != "")]
    rows = []
    for key, group in measured.sort_values("seed").groupby(CELL_KEYS, sort=True):
        status = group[RECOVERY_STATUS].astype(str)
        times = group.loc[status == RECOVERED, RECOVERY_TIME].astype(float).dropna()
        shown = [f"{t:.0f} s" if s == RECOVERED and np.isfinite(t) else s
                 for s, t in zip(status, group[RECOVERY_TIME].astype(float), strict=True)]
        rows.append({
            **dict(zip(CELL_KEYS, key, strict=True)), "n_seeds": int(group["seed"].nunique()),
            "n_recovered": int((status == RECOVERED).sum()), "n_no_drop": int((status == NO_DROP).sum()),
            "n_beyond_horizon": int((status == BEYOND_HORIZON).sum()),
            "recovery_mean_s": float(times.mean()) if len(times) else math.nan,
            "recovery_ci_half_width": ci_half_width(times, level),
            "recovery_median_s": float(times.median()) if len(times) else math.nan,
            "recovery_min_s": float(times.min()) if len(times) else math.nan,
            "recovery_max_s": float(times.max()) if len(times) else math.nan,
            "per_seed": ", ".join(f"seed {s}: {v}" for s, v in zip(group["seed"], shown, strict=True)),
        })
    return pd.DataFrame(rows, columns=columns)


def effective_recovery_s(status: pd.Series, time_s: pd.Series) -> np.ndarray:
    """Recovery time for ranking: the time when recovered, +inf beyond the horizon, NaN for "no drop" or null."""
    status = status.astype(object)
    out = np.where(status == RECOVERED, time_s.astype(float), np.nan)
    return np.where(status == BEYOND_HORIZON, np.inf, out)


TRAINING_COLUMNS = {"algorithm": str, "method": str, "seed": int, "stage": str, "env_steps": int,
                    "episode_reward": float}
"""Columns a training-curve file must hold (extra columns are ignored)."""
TRAINING_GRID_POINTS = 60  # env-step points of the Figure 4 curves


COMMON_RETURN = "common_return"
"""Optional training column: every line's episodes scored by one reward, trust-marl's Eq 7 (issue 16)."""


def training_reward_column(training: pd.DataFrame) -> str:
    """The reward Figure 4 draws: the common return where every row has one, else each line's own reward."""
    if COMMON_RETURN in training.columns and training[COMMON_RETURN].notna().all():
        return COMMON_RETURN
    return "episode_reward"


def training_curves(training: pd.DataFrame, level: float = CI_LEVEL,
                    points: int = TRAINING_GRID_POINTS, reward: str = "episode_reward") -> pd.DataFrame:
    """Figure 4: episodic `reward` per (algorithm, method) on a common env-step grid, mean and CI over seeds.

    Each seed's curve is sorted by env_steps and linearly interpolated onto `points` steps from the
    largest first step to the smallest last step of the seeds of that line, so every grid point has
    every seed (no extrapolation). Columns: algorithm, method, env_steps, mean, ci_half_width, n_seeds.
    """
    columns = ["algorithm", "method", "env_steps", "mean", "ci_half_width", "n_seeds"]
    rows = []
    for (algorithm, method), line in training.groupby(["algorithm", "method"], sort=True):
        curves = []
        for _, run in line.groupby("seed"):
            run = run.dropna(subset=["env_steps", reward]).sort_values("env_steps")
            if len(run):
                curves.append((run["env_steps"].to_numpy(dtype=float), run[reward].to_numpy(dtype=float)))
        if not curves:
            continue
        start, stop = max(c[0][0] for c in curves), min(c[0][-1] for c in curves)
        grid = np.linspace(start, stop, points) if stop > start else np.array([start])
        values = np.array([np.interp(grid, steps, reward) for steps, reward in curves])
        for k, step in enumerate(grid):
            rows.append({"algorithm": algorithm, "method": method, "env_steps": float(step),
                         "mean": float(values[:, k].mean()), "ci_half_width": ci_half_width(values[:, k], level),
                         "n_seeds": len(curves)})
    return pd.DataFrame(rows, columns=columns)


# ---------------------------------------------------------------- where trust matters (issue 29, item 7)

TRUST_CONTRASTS: tuple[tuple[str, str], ...] = (("trust-marl", "marl-gt"), ("trust-sensitive-hv", "game-theory"))
"""(a method with trust, the same method without it), the pairs of 'Where trust matters'."""
TRUST_STUDY_METRICS: dict[str, str] = {
    "collision_rate_pct": "conflicts",
    "mean_travel_time_s": "travel time",
    JERK_METRIC: "merge-zone jerk",
}
"""The metrics of 'Where trust matters', each lower-is-better, with their short names."""
EWMA = "ewma"
"""`trust.update` of Eq 17, the default (a spec that leaves `update` out has it)."""
HELPS, HURTS, NO_DIFFERENCE, TOO_FEW_PAIRS = "helps", "hurts", "no difference", "too few pairs"
TRUST_SETTING_COLUMNS = ["job_id", "controller", "policy", "trust_update", "alpha_hat", "tau", "scenario_but_update",
                         "scenario_but_alpha_tau"]


def verdict(mean_diff: float, ci_half_width: float) -> str:
    """The verdict on one paired difference (treated − baseline) of a lower-is-better metric: HELPS when its CI lies
    below zero, HURTS above, NO_DIFFERENCE when it holds zero, TOO_FEW_PAIRS when it is undefined (fewer than two
    seed pairs). docs/decisions/where_trust_matters.md, 'The verdict'."""
    if not (np.isfinite(mean_diff) and np.isfinite(ci_half_width)):
        return TOO_FEW_PAIRS
    if mean_diff + ci_half_width < 0.0:
        return HELPS
    if mean_diff - ci_half_width > 0.0:
        return HURTS
    return NO_DIFFERENCE


def verdict_text(treatment: str, mean_diff: float, ci_half_width: float) -> str:
    """`verdict` worded for its treatment: "trust helps", "trust hurts", "no difference", "too few pairs"."""
    word = verdict(mean_diff, ci_half_width)
    return f"{treatment} {word}" if word in (HELPS, HURTS) else word


def paired_between(
    episodes: pd.DataFrame, treated: tuple[str, str], baseline: tuple[str, str], *,
    metrics: Sequence[str] = tuple(PAIRED_METRICS), level: float = CI_LEVEL,
) -> pd.DataFrame:
    """`paired_differences` of one (variant, method) against another, which may lie in another variant: seed by
    seed at the same penetration and density. Within a variant that is `paired_differences` itself; across two
    variants it pairs the same seeds, so the same arrivals and drivers where the two scenarios draw them alike (two
    variants that differ only in `trust.update`). Columns: those of `paired_differences`, its `variant` and
    `method` the treated ones, plus `baseline_variant` and `baseline`."""
    episodes = with_variant(episodes)

    def cell(variant: str, method: str, label: str) -> pd.DataFrame:
        rows = episodes[(episodes[VARIANT] == variant) & (episodes["method"] == method)]
        return rows.assign(**{VARIANT: NO_VARIANT, "method": label})

    both = pd.concat([cell(*treated, "treated"), cell(*baseline, "baseline")], ignore_index=True)
    diffs = paired_differences(both, baseline="baseline", metrics=metrics, level=level)
    return diffs.assign(**{VARIANT: treated[0], "method": treated[1], "baseline_variant": baseline[0],
                           "baseline": baseline[1]})


def trust_settings(specs: Mapping[str, Mapping]) -> pd.DataFrame:
    """Per job, from its `_jobs/<job_id>.json` (`load.job_specs`): the `controller` that drives its CAVs (the
    method, or the registered method a matrix alias runs), its checkpoint's `policy` hash ("" without one),
    `trust_update`, `alpha_hat`, `tau`, and two keys that name its scenario but for the update
    (`scenario_but_update`: without `trust.update` and `trust.asymmetric`) and but for α̂ and τ
    (`scenario_but_alpha_tau`)."""
    rows = []
    for job_id, spec in specs.items():
        scenario = dict(spec.get("scenario") or {})
        trust = dict(scenario.get("trust") or {})

        def but(*names: str) -> str:
            kept = {name: value for name, value in trust.items() if name not in names}
            return json.dumps({**scenario, "trust": kept}, sort_keys=True, default=str)

        policy = spec.get("policy") or {}
        rows.append({"job_id": job_id, "controller": str(spec.get("controller") or spec.get("method") or ""),
                     "policy": str(policy.get("sha256", "")) if isinstance(policy, Mapping) else "",
                     "trust_update": str(trust.get("update", EWMA)),
                     "alpha_hat": float(trust.get("alpha_hat", math.nan)), "tau": float(trust.get("tau", math.nan)),
                     "scenario_but_update": but("update", "asymmetric"),
                     "scenario_but_alpha_tau": but("alpha_hat", "tau")})
    return pd.DataFrame(rows, columns=TRUST_SETTING_COLUMNS)


ARM_COLUMNS = ("controller", "policy", "trust_update", "scenario_but_update")


def _arms(episodes: pd.DataFrame, settings: pd.DataFrame | None) -> pd.DataFrame:
    """One row per (variant, method) of `episodes` with the ARM_COLUMNS its jobs' specs share. Without specs an
    arm's controller is its method and the rest is unknown (""); an arm whose jobs disagree (two scenarios under
    one label: merged folders) keeps its controller only, so it enters no update comparison."""
    arms = with_variant(episodes)[["job_id", VARIANT, "method"]]
    if settings is None or settings.empty:
        found = arms.drop_duplicates([VARIANT, "method"]).assign(controller=lambda f: f["method"])
        return found.assign(**{c: "" for c in ARM_COLUMNS[1:]})[[VARIANT, "method", *ARM_COLUMNS]]
    merged = arms.merge(settings, on="job_id", how="left")
    merged["controller"] = merged["controller"].replace("", np.nan).fillna(merged["method"])
    rows = []
    for (variant, method), group in merged.groupby([VARIANT, "method"], sort=True):
        row = {VARIANT: variant, "method": method, "controller": group["controller"].iloc[0]}
        single = all(group[c].nunique(dropna=False) == 1 and group[c].notna().all() for c in ARM_COLUMNS[1:])
        row.update({c: group[c].iloc[0] if single else "" for c in ARM_COLUMNS[1:]})
        rows.append(row)
    return pd.DataFrame(rows, columns=[VARIANT, "method", *ARM_COLUMNS])


def update_contrasts(
    episodes: pd.DataFrame, settings: pd.DataFrame, *, metrics: Sequence[str] = tuple(TRUST_STUDY_METRICS),
    level: float = CI_LEVEL,
) -> pd.DataFrame:
    """Two arms (a variant's method, or a matrix alias of it) whose CAVs the same controller and checkpoint drive,
    on scenarios that differ only in `trust.update`, one of them Eq 17: the other update minus Eq 17, paired by
    seed (`paired_between`). `comparison` reads "<method>: <update> − ewma" for one method in two variants, else
    "<method> − <baseline>: <update> − ewma" (an alias such as `trust-marl-robust` beside `trust-marl`)."""
    arms = _arms(episodes, settings)
    arms = arms[arms["scenario_but_update"] != ""]
    parts = []
    for _, group in arms.groupby(["controller", "policy", "scenario_but_update"], sort=True):
        for _, other in group[group["trust_update"] != EWMA].iterrows():
            for _, base in group[group["trust_update"] == EWMA].iterrows():
                diffs = paired_between(episodes, (other[VARIANT], other["method"]), (base[VARIANT], base["method"]),
                                       metrics=metrics, level=level)
                update = f"{other['trust_update']} − {EWMA}"
                same = other["method"] == base["method"]
                name = f"{other['method']}: {update}" if same else f"{other['method']} − {base['method']}: {update}"
                parts.append(diffs.assign(comparison=name, treatment=f"{other['trust_update']} update"))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


WHERE_TRUST_MATTERS_COLUMNS = ["comparison", "treatment", VARIANT, "baseline_variant", "method", "baseline",
                               "penetration", "density", "metric", "n_pairs", "mean_diff", "ci_half_width", "ci_low",
                               "ci_high", "verdict", "method_mean", "baseline_mean"]


def where_trust_matters(
    episodes: pd.DataFrame, settings: pd.DataFrame | None = None, *,
    metrics: Sequence[str] = tuple(TRUST_STUDY_METRICS), level: float = CI_LEVEL,
) -> pd.DataFrame:
    """Per variant and cell, each arm whose CAVs a method with trust drives (TRUST_CONTRASTS: `trust-marl` and
    a matrix alias of it such as `trust-marl-robust`, `trust-sensitive-hv`) minus the same variant's method
    without trust, seed by seed, on `metrics`, with its verdict; then, given the jobs' `trust_settings`,
    `update_contrasts`. Columns: WHERE_TRUST_MATTERS_COLUMNS (`baseline_variant` is `variant` for a trust
    contrast). docs/decisions/where_trust_matters.md, 'What is compared'."""
    episodes = with_variant(episodes)
    twin = dict(TRUST_CONTRASTS)
    arms = _arms(episodes, settings)
    plain = set(zip(arms[VARIANT], arms["method"], strict=True))
    parts = []
    for _, arm in arms[arms["controller"].isin(list(twin))].iterrows():
        base = twin[arm["controller"]]
        if (arm[VARIANT], base) in plain:
            diffs = paired_between(episodes, (arm[VARIANT], arm["method"]), (arm[VARIANT], base), metrics=metrics,
                                   level=level)
            parts.append(diffs.assign(comparison=f"{arm['method']} − {base}", treatment="trust"))
    if settings is not None and not settings.empty:
        parts.append(update_contrasts(episodes, settings, metrics=metrics, level=level))
    parts = [part for part in parts if not part.empty]
    if not parts:
        return pd.DataFrame(columns=WHERE_TRUST_MATTERS_COLUMNS)
    frame = pd.concat(parts, ignore_index=True)
    frame["verdict"] = [verdict_text(t, m, h) for t, m, h in
                        zip(frame["treatment"], frame["mean_diff"], frame["ci_half_width"], strict=True)]
    return frame[WHERE_TRUST_MATTERS_COLUMNS]


SINCE_SWITCH_KEYS = [VARIANT, "controller", "method", "trust_update", "since_switch_begin_s", "since_switch_end_s"]


def trust_since_switch_curves(table: pd.DataFrame, settings: pd.DataFrame | None = None) -> pd.DataFrame:
    """Mean trust towards deceptive drivers per time-since-switch bin, per (variant, controller, method,
    trust_update), pooled over cells and seeds weighted by observations (the `trust_since_switch` table).
    `controller` (the method that drives the CAVs: an alias's registered method) and `trust_update` come from the
    jobs' `trust_settings` (the method and "unknown" for a job without a spec). Columns: SINCE_SWITCH_KEYS,
    mean_trust, n_observations, n_drivers (summed over jobs), n_jobs."""
    table = with_variant(table)
    by_job = (settings if settings is not None else pd.DataFrame(columns=["job_id"])).set_index("job_id")

    def per_job(column: str) -> pd.Series:
        known = by_job[column] if column in by_job else pd.Series(dtype=object)
        return table["job_id"].map(known).astype(object).replace("", np.nan)

    table = table.assign(controller=per_job("controller").fillna(table["method"].astype(object)),
                         trust_update=per_job("trust_update").fillna("unknown"),
                         weighted=table["mean_trust"] * table["n_observations"])
    grouped = table.groupby(SINCE_SWITCH_KEYS, as_index=False).agg(
        weighted=("weighted", "sum"), n_observations=("n_observations", "sum"), n_drivers=("n_drivers", "sum"),
        n_jobs=("job_id", "nunique"))
    grouped.insert(len(SINCE_SWITCH_KEYS), "mean_trust", grouped["weighted"] / grouped["n_observations"])
    return grouped.drop(columns="weighted").sort_values(SINCE_SWITCH_KEYS, ignore_index=True)


SWEPT_TRUST_KEYS = ("alpha_hat", "tau", "trust.alpha_hat", "trust.tau")
"""Label parts (`<leaf>=<value>`, spec/variants.py) that name a point of an α̂ or τ sweep."""
SENSITIVITY_KEYS = ["base", "method", "penetration", "density", "alpha_hat", "tau"]


def sweep_base(label: str) -> str:
    """A variant label without its α̂ and τ parts: `deceptive,alpha_hat=0.3,tau=0.4` -> `deceptive`."""
    parts = [part for part in str(label).split(",") if part.split("=", 1)[0] not in SWEPT_TRUST_KEYS]
    return ",".join(part for part in parts if part)


def sensitivity_cells(
    episodes: pd.DataFrame, settings: pd.DataFrame, *, metrics: Sequence[str] = tuple(TRUST_STUDY_METRICS),
    level: float = CI_LEVEL,
) -> pd.DataFrame:
    """Each metric against α̂ and τ: per (base, method, penetration, density, alpha_hat, tau) the mean over seeds,
    CI half-width and seed count, where one (base, method, penetration, density) holds at least two (α̂, τ) points.
    α̂ and τ are read from the jobs' specs (`trust_settings`); `base` is the variant label without its α̂ and τ
    parts (`sweep_base`), so the points of one sweep share it and different driver mixes stay apart."""
    columns = [*SENSITIVITY_KEYS, "n_seeds"] + [f"{m}_{s}" for m in metrics for s in ("mean", "ci_half_width", "n")]
    merged = with_variant(episodes).merge(settings[["job_id", "alpha_hat", "tau"]], on="job_id")
    merged = merged[merged["penetration"] > 0].assign(base=lambda f: f[VARIANT].map(sweep_base))
    if merged.empty:
        return pd.DataFrame(columns=columns)
    points = merged.groupby(SENSITIVITY_KEYS[:4])[["alpha_hat", "tau"]].apply(
        lambda f: len(f.drop_duplicates())).rename("points").reset_index()
    merged = merged.merge(points[points["points"] >= 2].drop(columns="points"), on=SENSITIVITY_KEYS[:4])
    return pd.DataFrame(seed_summary_rows(merged, SENSITIVITY_KEYS, metrics, level), columns=columns)


SWITCH_WINDOW_S = 10.0
"""How far before and after a deceptive driver's switch `switch_fall` compares trust [s]: two 5 s bins, about
ten decision steps, the time a merge takes from the acceleration lane's start."""


def switch_fall(curves: pd.DataFrame, window_s: float = SWITCH_WINDOW_S) -> pd.DataFrame:
    """How far trust falls at the switch, per (variant, trust_update, method) of `trust_since_switch_curves`:
    `trust_before`, the mean over the bins in (−window_s, 0]; `trust_after`, over (0, window_s] (both weighted
    by observations, with their counts); `kept_share` = trust_after / trust_before. Trust falls faster under one
    update than another when its `kept_share` is lower on the same traffic
    (docs/decisions/where_trust_matters.md, 'Falls faster')."""
    columns = [VARIANT, "trust_update", "method", "trust_before", "n_before", "trust_after", "n_after", "kept_share"]
    rows = []
    for key, group in with_variant(curves).groupby([VARIANT, "trust_update", "method"], sort=True):
        row = dict(zip(columns[:3], key, strict=True))
        for side, inside in (("before", (group["since_switch_begin_s"] >= -window_s - 1e-9)
                              & (group["since_switch_end_s"] <= 1e-9)),
                             ("after", (group["since_switch_begin_s"] >= -1e-9)
                              & (group["since_switch_end_s"] <= window_s + 1e-9))):
            n = group.loc[inside, "n_observations"].to_numpy(dtype=float)
            mean = group.loc[inside, "mean_trust"].to_numpy(dtype=float)
            row[f"trust_{side}"] = float((mean * n).sum() / n.sum()) if n.sum() else math.nan
            row[f"n_{side}"] = int(n.sum())
        row["kept_share"] = row["trust_after"] / row["trust_before"] if row["trust_before"] else math.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=columns)
