"""Measurement (not a speed benchmark): trust towards each driving style (CAVs and deceptive drivers before and
after their switch included), split by the δ role that judged it, per method.

Runs the jobs of the given matrices (optionally one variant, some methods, some seeds) with `run_episode` and
records each δ observation of the collection window (role, the trusted vehicle's group, δ, T_ij right after the
update) where the `trust` table gets it (`TrustTotals.add_observations`), so the "all roles" rows equal what
`trustmarl report` reads from that table. Per method, group and role it prints the number of observations, the
share with δ = 1 and the mean over seeds of the per-seed mean trust with its 90 % confidence interval (t, seeds
as samples), the statistic of issue 7's single-style acceptance. Mean trust under Eq 17 follows the recent mean
δ, so a group whose δ = 1 share sits near τ is not separated by trust.

Backs: docs/decisions/trust_integration.md, 'Single-style populations, by role' (section 8) and 'CAV followers',
'Human close followers', and docs/decisions/where_trust_matters.md (trust towards aggressive drivers at
1,200 veh/h).

    .venv/bin/python bench/probes/trust_roles.py experiments/trust-single-{cooperative,normal,aggressive}.yaml
    .venv/bin/python bench/probes/trust_roles.py experiments/robustness.yaml --variant default-mix \
        --methods trust-marl game-theory --seeds 0 1
    .venv/bin/python bench/probes/trust_roles.py experiments/close-follower-readings-1200.yaml \
        --methods human game-theory trust-marl --close-follower-states
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from probe_jobs import add_selection_arguments, selected_jobs

from trustmarl_cli.metrics import trust_totals
from trustmarl_cli.report.stats import ci_half_width
from trustmarl_cli.spec import JobSpec
from trustmarl_cli.metrics.trust_totals import DECEPTIVE_AFTER, DECEPTIVE_BEFORE
from trustmarl_cli.traffic.drivers import STYLE_NAMES

ALL_ROLES = "all roles"
GROUP_NAMES = {**dict(enumerate(STYLE_NAMES)), DECEPTIVE_BEFORE: "deceptive, before its switch",
               DECEPTIVE_AFTER: "deceptive, after it"}  # trust_totals' reporting groups


COLUMNS = ("role", "group", "delta", "trust", "follower_speed", "leader_speed", "gap")  # of observations_of's rows


def observations_of(job: JobSpec) -> np.ndarray:
    """[n, 7] rows (COLUMNS) of one episode's δ observations in the collection window: role, style, δ, trust, and
    the judged vehicle's speed, the judging CAV's speed and the CAV's own-lane follower gap at the step [m/s, m]
    (the close follower's state; read for that role only)."""
    from trustmarl_cli.episode import trust_observer
    from trustmarl_cli.episode.loop import run_episode

    scenario, rows, state = job.scenario, [], {}
    original_add, original_observe = trust_totals.TrustTotals.add_observations, trust_observer.TrustObserver.observe

    def observing(self, time_s, road, human, accel_now, is_cav, slots):
        seen = original_observe(self, time_s, road, human, accel_now, is_cav, slots)
        state["step"] = np.stack([road.speed[seen.trusted], road.speed[seen.truster],
                                  human.own.follower_gap[seen.truster]], axis=1)
        return seen

    def recording(self, time_s, group, role, delta, trust, switched=None):
        if scenario.warmup_s <= time_s < scenario.end_of_collection_s and delta.size:
            rows.append(np.concatenate([np.stack([role, trust_totals.reporting_group(group, switched), delta, trust],
                                                 axis=1).astype(float), state["step"]], axis=1))  # the table's grouping
        return original_add(self, time_s, group, role, delta, trust, switched)

    trust_totals.TrustTotals.add_observations = recording
    trust_observer.TrustObserver.observe = observing
    try:
        run_episode(job)
    finally:
        trust_totals.TrustTotals.add_observations = original_add
        trust_observer.TrustObserver.observe = original_observe
    return np.concatenate(rows) if rows else np.zeros((0, len(COLUMNS)))


SPEED_BINS_MPS = (0.0, 25.0, 27.4, 29.0, 30.0, np.inf)  # 27.4: trust.evidence.free_road_speed_mps at Table 2
HEADWAY_BINS_S = (0.0, 1.0, 1.5, 2.0, 2.5, 3.0)  # up to relevant_time_gap_s


def close_follower_states(per_job: list[tuple[JobSpec, np.ndarray]]):
    """Per style and bin of the follower's speed, of its time headway, and for settled followers (1.5-3 s,
    |Δv| ≤ 0.1 m/s): close-follower observations and their δ = 1 share."""
    obs = np.concatenate([o for _, o in per_job]) if per_job else np.zeros((0, len(COLUMNS)))
    obs = obs[obs[:, 0] == trust_totals.ROLE_NAMES.index("close_follower")]
    speed, headway = obs[:, 4], obs[:, 6] / np.maximum(obs[:, 4], 1e-9)
    settled = (headway > 1.5) & (np.abs(obs[:, 4] - obs[:, 5]) <= 0.1)
    for s in np.unique(obs[:, 1]).astype(int):
        mine = obs[:, 1] == s
        cells = []
        for name, value, bins in (("speed", speed, SPEED_BINS_MPS), ("headway", headway, HEADWAY_BINS_S)):
            for lo, hi in zip(bins[:-1], bins[1:]):
                inside = mine & (value > lo) & (value <= hi)
                if inside.any():
                    cells.append((f"{name} ({lo:g}, {hi:g}]", int(inside.sum()), float(obs[inside, 2].mean())))
        if (mine & settled).any():
            cells.append(("settled, 1.5-3 s", int((mine & settled).sum()), float(obs[mine & settled, 2].mean())))
        yield GROUP_NAMES[s], cells


def summary_rows(per_job: list[tuple[JobSpec, np.ndarray]]):
    """Per (style, role): observations, pooled δ = 1 share, mean over seeds of the per-seed mean trust,
    its CI half-width and the number of seeds that had such an observation."""
    roles = [*trust_totals.ROLE_NAMES, ALL_ROLES]
    for s, style in GROUP_NAMES.items():
        for r, role in enumerate(roles):
            n_total, deltas, seed_means = 0, [], []
            for _, obs in per_job:
                mine = obs[(obs[:, 1] == s) & ((obs[:, 0] == r) | (role == ALL_ROLES))]
                if mine.size:
                    n_total += len(mine)
                    deltas.append(mine[:, 2])
                    seed_means.append(float(mine[:, 3].mean()))
            if not n_total:
                continue
            yield style, role, n_total, float(np.concatenate(deltas).mean()), float(np.mean(seed_means)), \
                ci_half_width(seed_means), len(seed_means)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_selection_arguments(parser)
    parser.add_argument("--close-follower-states", action="store_true",
                        help="also the close followers' δ = 1 share by speed, headway and settled following")
    args = parser.parse_args()
    jobs = selected_jobs(args)
    with ProcessPoolExecutor(args.jobs) as pool:
        per_job = list(zip(jobs, pool.map(observations_of, jobs)))
    print(f"{len(jobs)} episodes; trust = mean over seeds of each seed's mean T_ij right after an observation "
          "of that group")
    for method in sorted({job.method for job in jobs}):
        print(f"== {method}")
        print(f"{'group':<30} {'role':<16} {'n obs':>7} {'δ=1 share':>9} {'trust':>6}  90 % CI (seeds)")
        mine = [(job, obs) for job, obs in per_job if job.method == method]
        for style, role, n, share, mean, half, n_seeds in summary_rows(mine):
            interval = f"[{mean - half:.3f}, {mean + half:.3f}]" if np.isfinite(half) else "-"
            print(f"{style:<30} {role:<16} {n:7d} {share:9.3f} {mean:6.3f}  {interval} ({n_seeds})")
        if args.close_follower_states:
            print(f"{'group':<30} {'close follower':<20} {'n obs':>7} {'δ=1 share':>9}")
            for style, cells in close_follower_states(mine):
                for label, n, share in cells:
                    print(f"{style:<30} {label:<20} {n:7d} {share:9.3f}")


if __name__ == "__main__":
    main()
