"""Training matrix -> training jobs (content-addressed, `spec.training.TrainJobSpec`)."""

from __future__ import annotations

from trustmarl_cli.spec.training import TrainJobSpec, TrainMatrixSpec


def expand_training(matrix: TrainMatrixSpec, code_version: str) -> list[TrainJobSpec]:
    """Seeds x lines, seed by seed: every line gets seed s before any line gets seed s + 1, so a figure that
    spans sessions has the same seeds on every line wherever the run stops. The count is known up front."""
    return [
        TrainJobSpec(method=line.method, algorithm=line.algorithm, seed=seed, stage=matrix.stage, steps=matrix.steps,
                     episode=matrix.episode, learner=matrix.learner, code_version=code_version)
        for seed in matrix.seeds
        for line in matrix.expanded_lines()
    ]
