"""Measurement (not a speed benchmark): the δ evidence of Eq 18 by role and by the trusted vehicle's true style,
CAVs included, for chosen methods of one variant of a matrix.

Wraps `TrustObserver.observe` to record every judged pair (role, δ, the trusted vehicle's style from the demand
plan) over a whole episode (warm-up included) and prints, per method, the count and mean δ per style and role.
Mean trust under Eq 17 follows the recent mean δ, so a style whose mean δ sits near τ is not separated by trust.

Backs: docs/notes/where_trust_matters.md, 'CAVs distrust each other under the safe bound' and 'Trust towards
aggressive drivers at 1,200 veh/h' (cited from docs/decisions/where_trust_matters.md).

    .venv/bin/python bench/probes/trust_evidence_by_style.py experiments/robustness.yaml default-mix \
        --methods trust-marl game-theory --seeds 0 1
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from trustmarl_cli import __version__
from trustmarl_cli.control import available_methods
from trustmarl_cli.episode import fleet as fleet_module
from trustmarl_cli.episode import trust_observer
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.episode.trust_roles import ROLES
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.spec.load import load_matrix
from trustmarl_cli.traffic.drivers import STYLE_NAMES


def judged_pairs(job) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(style of the trusted vehicle, role, δ) of every pair the trust observer judged in one episode."""
    plans, records = [], []
    original_init, original_observe = fleet_module.Fleet.__init__, trust_observer.TrustObserver.observe

    def init(self, plan, population):
        original_init(self, plan, population)
        plans.append(plan)

    def observe(self, time_s, road, human, accel_now, is_cav, slots):
        found = original_observe(self, time_s, road, human, accel_now, is_cav, slots)
        if found.trusted.size:
            records.append((slots[found.trusted], found.role, found.delta))
        return found

    fleet_module.Fleet.__init__, trust_observer.TrustObserver.observe = init, observe
    try:
        run_episode(job)
    finally:
        fleet_module.Fleet.__init__, trust_observer.TrustObserver.observe = original_init, original_observe
    if not records:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    style = plans[-1].traits.style
    return (np.concatenate([style[s] for s, _, _ in records]), np.concatenate([r for _, r, _ in records]),
            np.concatenate([d for _, _, d in records]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("matrix", type=Path)
    parser.add_argument("variant", help="a variant label of the matrix ('' for a matrix without variants)")
    parser.add_argument("--methods", nargs="+", required=True)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    args = parser.parse_args()
    jobs = expand_matrix(load_matrix(args.matrix), __version__, known_methods=available_methods())
    for method in args.methods:
        chosen = [j for j in jobs if j.method == method and (j.variant or "") == args.variant and j.seed in args.seeds]
        parts = [judged_pairs(job) for job in chosen]
        style, role, delta = (np.concatenate(column) for column in zip(*parts))
        print(f"== {method}, {args.variant or '(no variant)'}, seeds {args.seeds}")
        for code, name in enumerate(STYLE_NAMES):
            mine = style == code
            if not mine.any():
                continue
            by_role = "; ".join(f"{ROLES[k]} n={int((mine & (role == k)).sum())} δ={delta[mine & (role == k)].mean():.2f}"
                                for k in range(len(ROLES)) if (mine & (role == k)).any())
            print(f"  {name:12s} n={int(mine.sum()):6d} mean δ={delta[mine].mean():.2f} | {by_role}")


if __name__ == "__main__":
    main()
