"""Read a matrix YAML into a validated MatrixSpec; all I/O of spec/ lives here."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import ValidationError

from trustmarl_cli.errors import SpecError
from trustmarl_cli.spec.models import MatrixSpec
from trustmarl_cli.spec.training import TrainMatrixSpec


def _field_path(location: tuple) -> str:
    """pydantic's error location as the user wrote it: `scenario.warmup_s`, `penetrations[0]`."""
    path = ""
    for part in location:
        path += f"[{part}]" if isinstance(part, int) else (f".{part}" if path else str(part))
    return path or "<root>"


def load_matrix(path: Path) -> MatrixSpec:
    """Load and validate an experiment matrix; raise SpecError with one line naming each bad field."""
    return _load(path, MatrixSpec)


def load_training_matrix(path: Path) -> TrainMatrixSpec:
    """Load and validate a training matrix; raise SpecError with one line naming each bad field."""
    return _load(path, TrainMatrixSpec)


def _load(path: Path, model):
    if not path.is_file():
        raise SpecError(f"{path}: matrix file not found")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise SpecError(f"{path}: malformed YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(raw, dict):
        raise SpecError(f"{path}: the matrix must be a mapping of keys, got {type(raw).__name__}")
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        problems = [f"{_field_path(err['loc'])}: {err['msg']}" for err in exc.errors()]
        raise SpecError(f"{path}: " + "; ".join(problems)) from None
