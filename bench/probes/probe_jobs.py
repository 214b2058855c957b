"""The job selection the probes share: matrices, then optionally one variant, some methods (or aliases) and some
seeds, expanded as `trustmarl run` expands them (so a probe runs the very episodes the matrix's jobs run).

Used by bench/probes/trust_roles.py and bench/probes/partner_history.py; backs no decision itself.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmarl_cli import __version__
from trustmarl_cli.control.registry import available_methods
from trustmarl_cli.plan.jobs import expand_matrix
from trustmarl_cli.spec import JobSpec
from trustmarl_cli.spec.load import load_matrix


def add_selection_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("matrices", nargs="+", type=Path)
    parser.add_argument("--variant", default=None, help="only this variant label of the matrices")
    parser.add_argument("--methods", nargs="+", default=None, help="only these methods (or aliases)")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="only these seeds")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")


def selected_jobs(args: argparse.Namespace) -> list[JobSpec]:
    return [job for path in args.matrices
            for job in expand_matrix(load_matrix(path), __version__, known_methods=available_methods())
            if (args.variant is None or job.variant == args.variant)
            and (args.methods is None or job.method in args.methods) and (args.seeds is None or job.seed in args.seeds)]
