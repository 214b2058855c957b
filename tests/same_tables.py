"""One check for the kernel tests: two episodes' metric tables are the same, column by column, apart from
`episodes.wall_time_s` (the only column that measures the machine)."""

from __future__ import annotations

import pandas as pd


def assert_same_tables(got: dict, want: dict) -> None:
    assert got.keys() == want.keys()
    for name in got:
        mine, theirs = (tables[name].to_pandas() for tables in (got, want))
        if name == "episodes":
            mine, theirs = mine.drop(columns="wall_time_s"), theirs.drop(columns="wall_time_s")
        pd.testing.assert_frame_equal(mine, theirs, check_exact=True, obj=name)
