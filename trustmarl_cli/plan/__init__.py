"""Matrix -> jobs: the pure expansion step between a validated spec and the runner."""

from trustmarl_cli.plan.jobs import expand_matrix

__all__ = ["expand_matrix"]
