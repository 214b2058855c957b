"""The README's result tables, generated from the committed report outputs in `docs/results/` (issue 30).

A published experiment is a folder `docs/results/<experiment>/` holding what `trustmarl report` wrote for it
(report.md, the PNGs, the summary CSVs) and a `source.json` (the matrix, the code version, the policies' hashes,
the date, the commands). README.md marks each generated table with

    <!-- results:<table> -->
    ...
    <!-- /results -->

and this module rewrites what lies between from the CSVs, so a table cannot drift from its data:

    python -m trustmarl_cli.report.readme             # rewrite README.md's tables
    python -m trustmarl_cli.report.readme --check     # exit 1 naming each table that differs (the test)
    python -m trustmarl_cli.report.readme publish RESULTS_DIR [RESULTS_DIR ...] --matrix M.yaml --to docs/results/X
        [--paired-against METHOD ...] [--training CURVES.parquet]

`publish` runs the report into the folder and writes its `source.json`. Rendering reads only the CSVs, never Parquet.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from trustmarl_cli.environment import run_environment
from trustmarl_cli.report.stats import HELPS, HURTS, NO_DIFFERENCE, TOO_FEW_PAIRS, verdict

RESULTS_ROOT = Path("docs/results")
SOURCE_FILE = "source.json"
BLOCK = re.compile(r"(<!-- results:(?P<name>[\w.-]+) -->\n)(?P<body>.*?)(<!-- /results -->)", re.DOTALL)
LEARNED = ("trust-marl", "marl-gt", "marl", "noncoop-marl")  # the learned methods, in the tables' order
SHOWN_LEARNED = ("trust-marl",)  # the learned rows of the learned-control tables; every method's rows: the reports
BASELINES = ("human", "rule-based", "game-theory")
METHOD_ORDER = {m: i for i, m in enumerate((*BASELINES, "trust-sensitive-hv", *LEARNED))}


# --- formatting ----------------------------------------------------------------------------------------------

def _num(value: float, digits: int) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _signed(value: float, digits: int) -> str:
    return "n/a" if math.isnan(value) else f"{value:+.{digits}f}".replace("-", "−")


def _diff(row: pd.Series, digits: int) -> str:
    """'+1.2 ± 0.3', bold when the paired CI excludes zero."""
    text = f"{_signed(row['mean_diff'], digits)} ± {_num(row['ci_half_width'], digits)}"
    return f"**{text}**" if bool(row["excludes_zero"]) else text


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _by_method(frame: pd.DataFrame) -> pd.DataFrame:
    order = frame["method"].map(lambda m: METHOD_ORDER.get(m, len(METHOD_ORDER)))
    return frame.assign(_order=order).sort_values(["penetration", "_order", "method"]).drop(columns="_order")


# --- the published folders -----------------------------------------------------------------------------------

def read_source(folder: Path) -> dict:
    path = folder / SOURCE_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no {SOURCE_FILE} (publish the experiment first)")
    return json.loads(path.read_text())


def _csv(folder: Path, name: str, *, as_text: bool = False) -> pd.DataFrame:
    """A published CSV; `as_text` keeps every cell a string ("n/a" stays "n/a", not NaN)."""
    path = folder / name
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (rerun `python -m trustmarl_cli.report.readme publish`)")
    return pd.read_csv(path, dtype=str, keep_default_na=False) if as_text else pd.read_csv(path)


def _link(folder: Path, name: str) -> str:
    """A published file as the README links it: under docs/results/, wherever the folder was read from."""
    return (RESULTS_ROOT / folder.name / name).as_posix()


def compact_command(command: str) -> str:
    """`--paired-against a --paired-against b` as `--paired-against a,b` (the CLI takes both), where the first was."""
    words = command.split()
    flags = [i for i, word in enumerate(words[:-1]) if word == "--paired-against"]
    if len(flags) < 2:
        return command
    baselines = ",".join(words[i + 1] for i in flags)
    dropped = {j for i in flags[1:] for j in (i, i + 1)}
    kept = [baselines if i == flags[0] + 1 else word for i, word in enumerate(words) if i not in dropped]
    return " ".join(kept)


def provenance(folder: Path) -> str:
    """One line under each table: the version, the matrix, the command and the full report (the date is in
    source.json)."""
    source = read_source(folder)
    note = f" {source['note']}" if source.get("note") else ""
    return (f"*{source['code_version']}, `{source['matrix']}`: `{compact_command(source['commands'][-1])}`.{note} "
            f"[Report]({_link(folder, 'report.md')}).*")


# --- the tables ----------------------------------------------------------------------------------------------

PAIRED_COLUMNS = (  # (metric, header, digits) of the learned-control table
    ("collision_rate_pct", "unsafe merges (%)", 1),
    ("mean_travel_time_s", "travel time (s)", 2),
    ("mean_merge_zone_rms_jerk_mps3", "merge-zone RMS jerk (m/s³)", 3),
)


def learned_control_rows(folder: Path, methods: Sequence[str] | None = None) -> list[list[str]]:
    """Rows of the learned-control table from one published folder: each method's mean and its paired difference to
    `human`, plus `bound_share` and `shield_share` for the learned methods; `human` itself from the baselines'
    means."""
    paired = _csv(folder, "paired_vs_human.csv")
    authority = _csv(folder, "learned_authority.csv").set_index(["method", "penetration"])
    paired = paired[paired["metric"].isin([m for m, _, _ in PAIRED_COLUMNS])]
    if methods is not None:
        paired = paired[paired["method"].isin(methods)]
    rows = []
    for penetration, at in paired.groupby("penetration", sort=True):
        if methods is None or "human" in methods:
            base = at.groupby("metric")["baseline_mean"].first()
            rows.append(["`human`", f"{penetration:g} %",
                         *(_num(base.get(m, math.nan), d) for m, _, d in PAIRED_COLUMNS), "", ""])
        for method, mine in _by_method(at).groupby("method", sort=False):
            by_metric = mine.set_index("metric")
            cells = [f"{_num(by_metric.loc[m, 'method_mean'], d)} ({_diff(by_metric.loc[m], d)})"
                     if m in by_metric.index else "n/a" for m, _, d in PAIRED_COLUMNS]
            share = authority.loc[(method, penetration)] if (method, penetration) in authority.index else None
            rows.append([f"`{method}`", f"{penetration:g} %", *cells,
                         _num(share["bound_share_mean"], 2) if share is not None and "bound_share_mean" in share else "",
                         _num(share["shield_share_mean"], 3) if share is not None else ""])
    return rows


def render_learned_900(root: Path) -> str:
    """`human` and `trust-marl` at 900 veh/h: marl-gt, marl and game-theory are Table 3's rows, rule-based is in
    Figure 5's table, the `idm` bound's runs (learned-900-idm) and every method's rows are in the full reports: the
    README's table describes the method as it runs now, in one screen."""
    folder = root / "learned-900"
    rows = learned_control_rows(folder, methods=("human", *SHOWN_LEARNED))
    header = ["method", "CAV", *(h for _, h, _ in PAIRED_COLUMNS), "`bound_share`", "`shield_share`"]
    return "\n\n".join([_table(header, rows), provenance(folder)])


TABLE3_ORDER = ("trust-marl", "marl-gt", "marl", "game-theory")  # the paper's Table 3 rows, top to bottom
TABLE3_METRICS = (("collision_rate_pct", "unsafe merges"), ("mean_travel_time_s", "travel time"),
                  ("mean_merge_zone_rms_jerk_mps3", "merge-zone jerk"))


def render_table3(root: Path) -> str:
    folder = root / "learned-900"
    data = _csv(folder, "table3_reductions.csv")
    order = {m: i for i, m in enumerate(TABLE3_ORDER)}
    data = data[data["method"].isin(TABLE3_ORDER)]
    data = data.assign(_order=data["method"].map(order)).sort_values("_order")
    rows = [[f"`{r['method']}`", str(int(r["n_pairs"])),
             *(f"{_signed(r[f'{m}_reduction_pct'], 1)} ± {_num(r[f'{m}_ci_half_width'], 1)}" for m, _ in TABLE3_METRICS)]
            for _, r in data.iterrows()]
    header = ["method", "pairs", *(f"{label} reduction (%)" for _, label in TABLE3_METRICS)]
    return "\n\n".join([_table(header, rows), what_trust_adds(folder),
                        f"*The runs of `{read_source(folder)['matrix']}` ([report]({_link(folder, 'report.md')})).*"])


def what_trust_adds(folder: Path) -> str:
    """Table 3's question in one sentence: `trust-marl` − `marl-gt`, paired seed by seed, per penetration, on the
    three metrics (paired_vs_marl_gt.csv); bold where the 90 % CI excludes zero."""
    paired = _csv(folder, "paired_vs_marl_gt.csv")
    mine = paired[(paired["method"] == "trust-marl") & paired["metric"].isin([m for m, *_ in WHERE_TRUST_COLUMNS])]
    parts = []
    for penetration, at in mine.groupby("penetration", sort=True):
        by_metric = at.set_index("metric")
        cells = [f"{name} {_diff(by_metric.loc[m], digits)} {unit}"
                 for m, name, digits, unit in WHERE_TRUST_COLUMNS if m in by_metric.index]
        parts.append(f"{penetration:g} % CAV: {', '.join(cells)}")
    pairs = int(mine["n_pairs"].max()) if len(mine) else 0
    return (f"What trust adds, `trust-marl` − `marl-gt` ({pairs} seed pairs, 90 % CI): {'; '.join(parts)}."
            if parts else "What trust adds: `marl-gt` was not paired against (`--paired-against marl-gt`).")


CAPACITY_COLUMNS = (("mean_travel_time_s", "travel time (s)", 1), ("mainline_throughput_vph", "mainline throughput (veh/h)", 0))


def render_learned_2400(root: Path) -> str:
    """`human` and `trust-marl` at 2,400 veh/h: does it jam or collide near capacity (the `idm` bound's runs and the
    other methods' rows: the full reports)."""
    folder = root / "learned-2400"
    paired = _csv(folder, "paired_vs_human.csv")
    safety = _csv(folder, "safety_events.csv").set_index("method")
    paired = paired[paired["metric"].isin([m for m, _, _ in CAPACITY_COLUMNS])]
    cells = paired[["density", "penetration"]].drop_duplicates()
    if len(cells) != 1:  # the table's rows are per method: one cell, or its means would mix cells
        raise ValueError(f"{folder}: the near-capacity table shows one cell, found {len(cells)} (density, penetration)")
    (density, penetration), = cells.itertuples(index=False)
    base, events = paired.groupby("metric")["baseline_mean"].first(), safety.loc["human"]
    rows = [["`human`", *(_num(base.get(m, math.nan), d) for m, _, d in CAPACITY_COLUMNS),
             str(int(events["n_collisions_total"])), str(int(events["n_teleports_total"]))]]
    for method, mine in _by_method(paired).groupby("method", sort=False):
        if method not in SHOWN_LEARNED:
            continue
        by_metric, events = mine.set_index("metric"), safety.loc[method]
        rows.append([f"`{method}`", *(f"{_num(by_metric.loc[m, 'method_mean'], d)} ({_diff(by_metric.loc[m], d)})"
                                      for m, _, d in CAPACITY_COLUMNS),
                     str(int(events["n_collisions_total"])), str(int(events["n_teleports_total"]))])
    header = [f"method ({density:,.0f} veh/h, {penetration:g} % CAV)", *(h for _, h, _ in CAPACITY_COLUMNS),
              "collisions", "teleports"]
    return "\n\n".join([_table(header, rows), provenance(folder)])


def render_figure4(root: Path) -> str:
    folder = root / "figure4"
    curves = _csv(folder, "training_curves.csv")
    final = (curves.sort_values("env_steps").groupby(["algorithm", "method"]).tail(1)
             .sort_values(["mean", "algorithm", "method"], ascending=[False, True, True]))
    steps = final["env_steps"].unique()
    rows = [[f"{r['algorithm'].upper()}" + (" + trust" if r["method"] == "trust-marl" else ""), str(int(r["n_seeds"])),
             *([] if len(steps) == 1 else [f"{r['env_steps']:.0f}"]), f"{_signed(r['mean'], 2)} ± {_num(r['ci_half_width'], 2)}"]
            for _, r in final.iterrows()]
    # one training length for every line goes into the header, several get a column
    header = ["line", "seeds", *(["decision steps", "common return at the end"] if len(steps) != 1
                                 else [f"common return after {steps[0]:,.0f} decision steps"])]
    return "\n\n".join([_table(header, rows), provenance(folder)])


WHERE_TRUST_COLUMNS = (("collision_rate_pct", "conflicts", 1, "points"), ("mean_travel_time_s", "travel time", 2, "s"),
                       ("mean_merge_zone_rms_jerk_mps3", "jerk", 3, "m/s³"))
"""The robustness table's metrics: column, name, digits, unit (every one better lower)."""
ROBUSTNESS_COMPARISONS = (  # (README header, CSV, where_trust_matters.csv's comparison or the paired method)
    ("`trust-marl` − `marl-gt`", "where_trust_matters.csv", "trust-marl − marl-gt"),
    ("`trust-sensitive-hv` − `game-theory`", "where_trust_matters.csv", "trust-sensitive-hv − game-theory"),
    ("asymmetric − Eq 17 (`trust-marl`)", "where_trust_matters.csv", "trust-marl-robust − trust-marl: asymmetric − ewma"),
    ("trained against deception − `trust-marl`", "paired_vs_trust_marl.csv", "trust-marl-deception"),
    ("fleet-shared: `trust-marl` − `marl-gt`", "where_trust_matters.csv", "trust-marl-fleet − marl-gt"),
    ("fleet-shared: `trust-sensitive-hv` − `game-theory`", "where_trust_matters.csv",
     "trust-sensitive-hv-fleet − game-theory"),
)
TRUST_CHANGED_METHODS = ("trust-marl", "trust-sensitive-hv", "trust-marl-fleet", "trust-sensitive-hv-fleet")


def _reached(rows: pd.DataFrame, word: str) -> list[str]:
    """The metrics of one comparison on one variant whose verdict is `word` (helps or hurts), as 'travel time
    +0.57 ± 0.50 s' (the column says which: no bold needed)."""
    by_metric = rows.set_index("metric")
    parts = []
    for metric, name, digits, unit in WHERE_TRUST_COLUMNS:
        if metric not in by_metric.index:
            continue
        r = by_metric.loc[metric]
        if verdict(r["mean_diff"], r["ci_half_width"]) == word:
            parts.append(f"{name} {_signed(r['mean_diff'], digits)} ± {_num(r['ci_half_width'], digits)} {unit}")
    return parts


def _matrix_order(folder: Path, variants: pd.Series) -> list[str]:
    """`variants` in the order the published matrix lists them (source.json's matrix text), others after it."""
    import yaml

    listed = yaml.safe_load(read_source(folder).get("matrix_text", "")) or {}
    order = [v.get("name") for v in listed.get("variants") or [] if isinstance(v, dict)]
    found = list(dict.fromkeys(variants))
    return [v for v in order if v in found] + [v for v in found if v not in order]


def render_where_trust_matters(root: Path) -> str:
    """Issue 29's robustness study, one row per comparison: on which variants and metrics it helps or hurts (its
    paired 90 % CI excludes zero) and how many of its differences are no difference (where_trust_matters.csv; the
    deception-trained policy from paired_vs_trust_marl.csv), then a tally of every paired difference. The table per
    variant is in the full report."""
    folder = root / "robustness"
    metrics = [m for m, *_ in WHERE_TRUST_COLUMNS]
    sources = {}
    for name, key in (("where_trust_matters.csv", "comparison"), ("paired_vs_trust_marl.csv", "method")):
        frame = _csv(folder, name)
        sources[name] = (frame[frame["metric"].isin(metrics)].assign(variant=lambda f: f["variant"].fillna("")), key)
    diffs = sources["where_trust_matters.csv"][0]
    variants = _matrix_order(folder, diffs["variant"])
    rows, shown = [], []
    for header, name, selected in ROBUSTNESS_COMPARISONS:
        frame, key = sources[name]
        mine = frame[frame[key] == selected]
        if mine.empty:  # a comparison the published matrix did not run
            continue
        shown.append(mine)
        cells = []
        for word in (HELPS, HURTS):
            where = [f"`{v or '(none)'}`: {', '.join(found)}" for v in variants
                     if (found := _reached(mine[mine["variant"] == v], word))]
            cells.append("; ".join(where) or "nowhere")
        neutral = sum(verdict(m, h) == NO_DIFFERENCE for m, h in zip(mine["mean_diff"], mine["ci_half_width"],
                                                                     strict=True))
        rows.append([header, *cells, f"{neutral} of {len(mine)}"])
    everything = pd.concat(shown, ignore_index=True) if shown else pd.DataFrame(columns=["mean_diff", "ci_half_width",
                                                                                        "n_pairs"])
    words = pd.Series([verdict(m, h) for m, h in zip(everything["mean_diff"], everything["ci_half_width"],
                                                     strict=True)], dtype=object).value_counts()
    pairs = int(everything["n_pairs"].max()) if len(everything) else 0
    named = ", ".join(f"`{v}`" for v in variants if v) or "(none)"
    tally = (f"*{len(everything)} paired differences on {named} ({pairs} seed pairs each): "
             f"{int(words.get(HELPS, 0))} help, {int(words.get(HURTS, 0))} hurt, "
             f"{int(words.get(NO_DIFFERENCE, 0))} no difference"
             + (f", {int(words[TOO_FEW_PAIRS])} too few pairs" if TOO_FEW_PAIRS in words else "")
             + " (chance alone: one in ten).*")
    changed = _csv(folder, "trust_changed_games.csv")
    shares = changed.loc[changed["method"].isin(TRUST_CHANGED_METHODS), "pooled_share"]
    if len(shares):  # against the same game typed without trust, on the same state; per method: the full report
        tally = (tally[:-1] + f" Trust changed the game's solution in {100 * shares.min():.1f}-"
                 f"{100 * shares.max():.1f} % of the trust-typed games.*")
    header = ["comparison", HELPS, HURTS, NO_DIFFERENCE]
    return "\n\n".join([_table(header, rows), tally, provenance(folder)])


def render_trust_sensitivity(root: Path) -> str:
    """The α̂ × τ sweep in one sentence: per method the widest span of its mean conflicts over the sweep's points on
    any scenario (and the number of points where one is not the full α̂ × τ grid), then how far travel time and jerk
    move at most over any method's and scenario's sweep. Per point: the full report."""
    folder = root / "trust-sensitivity"
    cells = _csv(folder, "sensitivity.csv")
    full_grid = cells["alpha_hat"].nunique() * cells["tau"].nunique()
    spans, spread, partial = [], {}, []
    for method, mine in cells.groupby("method", sort=True):
        widest = 0.0
        for base, group in mine.groupby("base", sort=True):
            widest = max(widest, float(group["collision_rate_pct_mean"].max() - group["collision_rate_pct_mean"].min()))
            if len(group) != full_grid:
                partial.append(f"`{method}` on `{base}`: {len(group)} of {full_grid} points")
            for metric in ("mean_travel_time_s", "mean_merge_zone_rms_jerk_mps3"):
                span = float(group[f"{metric}_mean"].max() - group[f"{metric}_mean"].min())
                spread[metric] = max(spread.get(metric, 0.0), span)
        spans.append(f"{_num(widest, 1)} points (`{method}`)")
    bases = ", ".join(f"`{b}`" for b in sorted(cells["base"].unique()))
    sentence = (f"On {bases}, conflicts span at most {' and '.join(spans)} over the sweep, travel time "
                f"{_num(spread.get('mean_travel_time_s', math.nan), 2)} s and merge-zone jerk "
                f"{_num(spread.get('mean_merge_zone_rms_jerk_mps3', math.nan), 3)} m/s³"
                + (f" ({'; '.join(partial)})" if partial else "") + ".")
    return sentence + "\n\n" + provenance(folder)


def paper_claims_table(folder: Path, keys: Sequence[str]) -> str:
    """The report's verdict on each of the paper's headline numbers in `keys` (paper_vs_measured.csv): where the paper
    says it, what it printed, what these runs measured, and the verdict."""
    claims = _csv(folder, "paper_vs_measured.csv", as_text=True).set_index("key")
    rows = [[f"{key.replace('_', ' ')} ({claims.loc[key, 'section'].split(',')[0]})", claims.loc[key, "paper"],
             claims.loc[key, "measured"], f"**{claims.loc[key, 'verdict']}**"] for key in keys if key in claims.index]
    return _table(["the paper's claim", "paper", "here", "verdict"], rows)


FIGURE5_FOLDER = "paper-short"  # the published Figure 5 runs (paper.yaml's cells at a shorter horizon)
FIGURE5_DENSITY = 900.0  # the density of the paper's Figure 5 claims [veh/h]
FIGURE5_CLAIMS = ("collisions", "travel_time", "jerk")
FIGURE5_COLUMNS = tuple((m, label, 1 if d == 2 else d) for m, label, d in PAIRED_COLUMNS)  # four values a cell


def render_figure5(root: Path) -> str:
    """Figure 5 at its claims' density: per method each metric's mean at every CAV penetration, low to high, then the
    report's verdict on the paper's Figure 5 numbers."""
    folder = root / FIGURE5_FOLDER
    cells = _by_method(_csv(folder, "cells.csv"))
    cells = cells[cells["density"] == FIGURE5_DENSITY]
    penetrations = sorted(cells["penetration"].unique())
    rows = []
    for method in dict.fromkeys(cells["method"]):
        mine = cells[cells["method"] == method].set_index("penetration")
        rows.append([f"`{method}`", *(" / ".join(_num(mine[f"{m}_mean"].get(p, math.nan), d) for p in penetrations)
                                      for m, _, d in FIGURE5_COLUMNS)])
    at = " / ".join(f"{p:g}" for p in penetrations)
    header = [f"method ({at} % CAV)", *(label for _, label, _ in FIGURE5_COLUMNS)]
    return "\n\n".join([_table(header, rows), paper_claims_table(folder, FIGURE5_CLAIMS), provenance(folder)])


def _recovery_cell(r: pd.Series) -> str:
    """One method and demand of Table 4: the median and range over the seeds that recovered and how many did (the
    paper's claim is judged on medians; a mean's CI over a few seeds says little), then the runs that never fell below
    90 % ("no drop") and those still below at the horizon, never folded into a number."""
    parts = []
    if r["n_recovered"]:
        parts.append(f"{_num(r['recovery_median_s'], 0)} s ({_num(r['recovery_min_s'], 0)}-"
                     f"{_num(r['recovery_max_s'], 0)}; {int(r['n_recovered'])} of {int(r['n_seeds'])})")
    if r["n_beyond_horizon"]:
        parts.append(f"{int(r['n_beyond_horizon'])} > horizon")
    if r["n_no_drop"]:
        parts.append(f"{int(r['n_no_drop'])} no drop")
    return "; ".join(parts) or "n/a"


def render_table4(root: Path) -> str:
    """Table 4: recovery time after the CAV share drops, one row per method, one column per demand."""
    folder = root / "recovery"
    data = _by_method(_csv(folder, "table4_recovery.csv"))
    densities = sorted(data["density"].unique())
    cells = {(r["method"], r["density"]): _recovery_cell(r) for _, r in data.iterrows()}
    rows = [[f"`{method}`", *(cells.get((method, d), "n/a") for d in densities)]
            for method in dict.fromkeys(data["method"])]
    header = ["method", *(f"{d:,.0f} veh/h" for d in densities)]
    return "\n\n".join([_table(header, rows), paper_claims_table(folder, ("recovery",)), provenance(folder)])


RENDERERS: dict[str, Callable[[Path], str]] = {
    "figure5": render_figure5,
    "learned-900": render_learned_900,
    "table3": render_table3,
    "table4": render_table4,
    "learned-2400": render_learned_2400,
    "figure4": render_figure4,
    "where-trust-matters": render_where_trust_matters,
    "trust-sensitivity": render_trust_sensitivity,
}


# --- the README ----------------------------------------------------------------------------------------------

def rewrite(readme_text: str, root: Path = RESULTS_ROOT) -> str:
    """README text with every results block regenerated; an unknown block name raises."""
    def fill(match: re.Match) -> str:
        name = match["name"]
        if name not in RENDERERS:
            raise KeyError(f"README block 'results:{name}': no such table ({', '.join(RENDERERS)})")
        return f"{match.group(1)}{RENDERERS[name](root)}\n{match.group(4)}"

    return BLOCK.sub(fill, readme_text)


def stale_blocks(readme_text: str, root: Path = RESULTS_ROOT) -> list[str]:
    """Names of the blocks whose text differs from what `rewrite` would write."""
    fresh = {m["name"]: m["body"] for m in BLOCK.finditer(rewrite(readme_text, root))}
    return [m["name"] for m in BLOCK.finditer(readme_text) if fresh.get(m["name"]) != m["body"]]


# --- publishing ----------------------------------------------------------------------------------------------

def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def publish(results: Sequence[Path], matrix: Path, to: Path, *, paired_against: Sequence[str] = (),
            training: Sequence[Path] = (), note: str = "", today: dt.date | None = None) -> Path:
    """Report `results` into `to` and write its source.json: the matrix (path and text), the code version, each
    learned method's policy hash as the jobs recorded it, the date and the commands that reproduce it."""
    from trustmarl_cli import __version__
    from trustmarl_cli.report.build import build_report, build_training_report, method_list

    paired_against = method_list(paired_against)
    if results:
        build_report(list(results), to, training=training, paired_baselines=paired_against or None)
    else:  # training curves alone: Figure 4
        build_training_report(list(training), to)
    (to / "report.html").unlink(missing_ok=True)  # the same report with every image inlined: too big for git
    policies: dict[str, str] = {}
    for folder in results:
        for spec_file in sorted(Path(folder).glob("_jobs/*.json")):
            job = json.loads(spec_file.read_text())
            if job.get("policy"):
                policies.setdefault(job["method"], job["policy"]["sha256"])
    for curves in training:
        policies.setdefault(f"curves:{Path(curves).name}", _sha256(Path(curves)))
    run = "trustmarl train" if matrix.parent.name == "train" else "trustmarl run"
    report_args = " ".join([*map(str, results), *map(str, training),
                            *([f"--paired-against {','.join(paired_against)}"] if paired_against else [])])
    source = {
        "experiment": to.name,
        "matrix": matrix.as_posix(),
        "matrix_text": matrix.read_text(),
        "code_version": __version__,
        "policies": policies,
        "date": (today or dt.date.today()).isoformat(),
        "commands": [f"{run} {matrix.as_posix()} --jobs 2", f"trustmarl report {report_args}".strip()],
        "environment": run_environment(),  # of the machine that publishes: run and publish on the same one
        **({"note": note} if note else {}),
    }
    (to / SOURCE_FILE).write_text(json.dumps(source, indent=1, sort_keys=True) + "\n")
    return to / SOURCE_FILE


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m trustmarl_cli.report.readme", description=__doc__.split("\n")[0])
    parser.add_argument("--readme", type=Path, default=Path("README.md"))
    parser.add_argument("--root", type=Path, default=RESULTS_ROOT, help="the published experiments")
    parser.add_argument("--check", action="store_true", help="exit 1 when a table differs; write nothing")
    sub = parser.add_subparsers(dest="command")
    pub = sub.add_parser("publish", help="report results folders into docs/results/<experiment> with source.json")
    pub.add_argument("results", type=Path, nargs="*", help="results folders (none: a training report of --training)")
    pub.add_argument("--matrix", type=Path, required=True)
    pub.add_argument("--to", type=Path, required=True)
    pub.add_argument("--paired-against", action="append", default=[])
    pub.add_argument("--training", type=Path, action="append", default=[])
    pub.add_argument("--note", default="", help="one sentence for the README line, e.g. where a baseline's runs come from")
    args = parser.parse_args(argv)
    if args.command == "publish":
        print(publish(args.results, args.matrix, args.to, paired_against=args.paired_against, training=args.training,
                      note=args.note))
        return 0
    text = args.readme.read_text()
    if args.check:
        stale = stale_blocks(text, args.root)
        for name in stale:
            print(f"{args.readme}: table 'results:{name}' differs from {args.root}/ "
                  f"(run `python -m trustmarl_cli.report.readme`)", file=sys.stderr)
        return 1 if stale else 0
    args.readme.write_text(rewrite(text, args.root))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
