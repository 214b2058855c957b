"""Parquet results -> statistics per cell -> figures -> `report.md` (issue 2, section 7).

`load` reads a table and skips bad files with warnings, `stats` holds the pure
per-cell statistics, `figures` draws the PNGs, `build` writes the report.
"""

from __future__ import annotations

from trustmarl_cli.report.build import build_report
from trustmarl_cli.report.load import load_table

__all__ = ["build_report", "load_table"]
