"""Check the files the jobs will read, before any job runs or anything is written.

A job reads the network sources when it builds its network; a missing file
found there would fail every job, one worker at a time. Checking each distinct
geometry once up front turns it into one error naming the file.

Checkpoints: no method loads one yet. When the MARL methods do, their
checkpoint path (exists, readable) and its observation layout (matches the
encoder the job will build) are checked here too, raising CheckpointError
naming the file and the mismatching field.
"""

from __future__ import annotations

from collections.abc import Iterable

from trustmarl_cli.sim.network import filled_sources
from trustmarl_cli.spec.models import GeometrySpec, JobSpec


def check_inputs(jobs: Iterable[JobSpec]) -> None:
    """Raise SimulationError naming the first missing network source file of any job."""
    seen: set[GeometrySpec] = set()
    for job in jobs:
        geometry = job.scenario.geometry
        if geometry not in seen:
            seen.add(geometry)
            filled_sources(geometry)
