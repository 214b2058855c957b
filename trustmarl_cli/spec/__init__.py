"""Validated experiment specifications (pydantic, frozen, extra="forbid")."""

from trustmarl_cli.spec.load import load_matrix, load_training_matrix
from trustmarl_cli.spec.models import (
    DriverPopulationSpec,
    DriverStyleSpec,
    GeometrySpec,
    JobSpec,
    MatrixSpec,
    ScenarioSpec,
)

__all__ = [
    "DriverPopulationSpec",
    "DriverStyleSpec",
    "GeometrySpec",
    "JobSpec",
    "MatrixSpec",
    "ScenarioSpec",
    "load_matrix",
    "load_training_matrix",
]
