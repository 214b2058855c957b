"""Benchmark: a `trust-sensitive-hv` episode (trust, rewards, games every decision step) against bare `sumo`.

Same scenario for both, in one run (helpers of bench/episode.py): 900 veh/h,
70 % CAVs, paper timing (1 h warm-up + 5 h collection). Target: within 2.5x.

    .venv/bin/python bench/trust.py
    .venv/bin/python bench/trust.py --method game-theory --duration 3600
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episode import compare_with_bare_sumo, episode_parser, job_from, print_comparison  # noqa: E402

TARGET_RATIO = 2.5


def main() -> None:
    args = episode_parser(__doc__.splitlines()[0], method="trust-sensitive-hv", penetration=70.0).parse_args()
    job = job_from(args)
    comparison = compare_with_bare_sumo(job, args.repeat)
    trust = comparison.tables["trust"].to_pandas()
    episode = comparison.tables["episodes"].to_pylist()[0]
    print(f"games played: {int(trust.n_games.sum())}, cooperative: {int(trust.n_cooperative_games.sum())}, "
          f"δ observations: {int(trust.n_observations.sum())}, mean λ: {episode['mean_lambda']:.3f}")
    print_comparison(job, comparison, target=TARGET_RATIO)


if __name__ == "__main__":
    main()
