"""The project's exception types; cli.py maps each to an exit code."""

from __future__ import annotations


class TrustmarlError(Exception):
    """Base class: a user-facing problem with a one-line message."""

    exit_code = 1


class SpecError(TrustmarlError):
    """A matrix or scenario specification is invalid (names the field)."""

    exit_code = 2


class UnknownMethodError(SpecError):
    """A method name is not in the controller registry."""


class OutputError(TrustmarlError):
    """The output directory cannot be written, or holds something unexpected."""

    exit_code = 3


class FolderInUseError(OutputError):
    """Another run holds the output folder's lock (names the process)."""

    exit_code = 8


class ResultsError(TrustmarlError):
    """A results folder is missing or holds unreadable Parquet."""

    exit_code = 4


class SimulationError(TrustmarlError):
    """SUMO failed to build a network or run an episode."""

    exit_code = 5


class CheckpointError(TrustmarlError):
    """A policy checkpoint is missing or does not fit the observation layout."""

    exit_code = 6


def names_listed(items: list[str], limit: int = 5) -> str:
    """'a, b, c' for an error line; past `limit` names, '(+N more)'."""
    shown = ", ".join(items[:limit])
    return shown if len(items) <= limit else f"{shown} (+{len(items) - limit} more)"


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type when the message is empty), for a one-line error."""
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
