"""Shared fixtures: one loopback Dask cluster for every test that needs one."""

from __future__ import annotations

import os

import fakes
import pytest


@pytest.fixture(scope="session")
def dask_cluster(tmp_path_factory):
    """Two single-threaded worker processes on 127.0.0.1, as CI runs them (no dashboard).

    The fakes' state folder is set before the workers start, so they inherit it.
    Dask's default `allowed-failures` (3) holds: a job that kills its worker is
    tried on 4 workers (the nannies restart them) before it fails.
    """
    import dask
    import distributed  # installed by `make test` (the dask extra): a missing install must fail, not skip

    from trustmarl_cli.run.executor import QUIET_WORKER_CONFIG

    os.environ.setdefault(fakes.STATE_ENV, str(tmp_path_factory.mktemp("dask-state")))
    with dask.config.set(QUIET_WORKER_CONFIG):
        cluster = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
        )
    try:
        yield cluster
    finally:
        cluster.close()
