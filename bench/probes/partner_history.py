"""Measurement: at each trust-typed lane-change game, had the ego (or, under fleet sharing, any CAV) judged its
partner before? A partner never judged reads T(0) = 0.5 >= τ, exactly as the no-trust twin types a human, so only
games with history can come out otherwise.

    PYTHONPATH=. .venv/bin/python bench/probes/partner_history.py experiments/robustness.yaml \
        --variant default-mix --methods trust-sensitive-hv trust-marl trust-sensitive-hv-fleet trust-marl-fleet \
        --seeds 0 1

Counts game-steps (a game is solved at every step its ego plays it, and the learned gate solves its proposals too),
whole episode, warm-up included. A partner that closes gaps (`DriverParams.closes_gaps`: the aggressive style, a
deceptive one after its switch) is counted apart.

Backs: docs/decisions/trust_sharing.md (why trust typed so few games, and what fleet sharing changes).
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from probe_jobs import add_selection_arguments, selected_jobs

from trustmarl_cli.spec import JobSpec

COLUMNS = ("partner_is_cav", "partner_closes_gaps", "judged_before", "trust")


def games_of(job: JobSpec) -> np.ndarray:
    """One row per trust-typed game with a partner: COLUMNS."""
    from trustmarl_cli.control import games_kernel, learned
    from trustmarl_cli.episode.loop import run_episode
    from trustmarl_cli.trust.update import TrustView

    rows: list[tuple[float, float, float, float]] = []
    solve = games_kernel.solve_games_fused

    def recording(state, cav_index, params, trust=None):
        solved = solve(state, cav_index, params, trust)
        view = getattr(trust, "view", trust)  # a perturbed view wraps the episode's
        if solved is not None and isinstance(view, TrustView):
            ego, follower = solved.ego[solved.near], solved.follower[solved.near]
            judged = view.memory.known(view.trusting_rows[ego], view.rows[follower])
            rows.extend(zip(state.is_cav[follower].astype(float), state.params.closes_gaps[follower].astype(float),
                            judged.astype(float), view.between(ego, follower), strict=True))
        return solved

    games_kernel.solve_games_fused = recording
    learned.solve_games_fused = recording
    run_episode(job)
    return np.array(rows, dtype=float).reshape(-1, len(COLUMNS))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_selection_arguments(parser)
    args = parser.parse_args()
    jobs = selected_jobs(args)
    with ProcessPoolExecutor(args.jobs) as pool:
        per_job = list(zip(jobs, pool.map(games_of, jobs), strict=True))
    print(f"{len(jobs)} episodes; per method, pooled over seeds: game-steps, the share whose partner was judged "
          "before, mean T where it was, and the share typed below τ")
    print(f"{'method':<26} {'partner':<24} {'games':>7} {'judged':>7} {'T judged':>8} {'T < τ':>6}")
    for method in sorted({job.method for job, _ in per_job}):
        games = np.concatenate([g for job, g in per_job if job.method == method])
        tau = next(job.scenario.trust.tau for job, _ in per_job if job.method == method)
        for label, mine in (("CAV", games[:, 0] == 1), ("human, keeps gaps", (games[:, 0] == 0) & (games[:, 1] == 0)),
                            ("human, closes gaps", (games[:, 0] == 0) & (games[:, 1] == 1))):
            g = games[mine]
            if not len(g):
                continue
            judged = g[:, 2] == 1
            t_judged = g[judged, 3].mean() if judged.any() else float("nan")
            print(f"{method:<26} {label:<24} {len(g):7d} {judged.mean():7.3f} {t_judged:8.3f} "
                  f"{np.mean(g[:, 3] < tau):6.3f}")


if __name__ == "__main__":
    main()
