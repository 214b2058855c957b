"""Matrix -> jobs: the pure expansion step between a validated spec and the runner, plus the input checks."""

from trustmarl_cli.plan.inputs import check_inputs
from trustmarl_cli.plan.jobs import expand_matrix

__all__ = ["check_inputs", "expand_matrix"]
