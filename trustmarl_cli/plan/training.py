"""Training matrix -> training jobs (content-addressed, `spec.training.TrainJobSpec`)."""

from __future__ import annotations

from trustmarl_cli.spec.training import TrainJobSpec, TrainMatrixSpec


def expand_training(matrix: TrainMatrixSpec, code_version: str) -> list[TrainJobSpec]:
    """Lines x seeds, in that order; the count is known up front."""
    return [
        TrainJobSpec(method=line.method, algorithm=line.algorithm, seed=seed, stage=matrix.stage, steps=matrix.steps,
                     episode=matrix.episode, learner=matrix.learner, code_version=code_version)
        for line in matrix.expanded_lines()
        for seed in matrix.seeds
    ]
