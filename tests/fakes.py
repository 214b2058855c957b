"""Stand-ins for the SUMO episode, importable by loky workers and by killed writer processes.

They return tables that follow metrics/schema.py, so runner and store tests run
in seconds without libsumo.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pyarrow as pa

from trustmarl_cli.metrics.schema import EPISODES_SCHEMA, FLOWS_SCHEMA, TRUST_SCHEMA, VEHICLES_SCHEMA
from trustmarl_cli.spec.models import JobSpec, MatrixSpec, ScenarioSpec

KNOWN_METHODS = ["human", "rule-based"]
FAILING_SEED = 1
STATE_ENV = "TRUSTMARL_TEST_STATE"  # a folder where fakes leave markers (attempts, pids, "holding")
OUT_ENV = "TRUSTMARL_TEST_OUT"  # the results folder, for the fake that freezes mid-write


def tiny_matrix(**overrides) -> MatrixSpec:
    """A 2 x 2 x 2 x 2 matrix with a short scenario."""
    fields = {
        "name": "tiny",
        "methods": ["human", "rule-based"],
        "penetrations": [0, 50],
        "densities": [300, 600],
        "seeds": [0, 1],
        "scenario": ScenarioSpec(warmup_s=10, duration_s=20),
    }
    fields.update(overrides)
    return MatrixSpec(**fields)


def make_job(seed: int = 0, method: str = "human", penetration: float = 30.0, density: float = 600.0) -> JobSpec:
    return JobSpec(
        method=method,
        penetration=penetration,
        density=density,
        seed=seed,
        scenario=ScenarioSpec(warmup_s=10, duration_s=20),
        code_version="test",
    )


def _row(schema: pa.Schema, job_id: str, value: float, **given) -> dict:
    """One row with every column filled by a type-appropriate placeholder."""
    row = {}
    for field in schema:
        if field.name in given:
            row[field.name] = given[field.name]
        elif field.name == "job_id":
            row[field.name] = job_id
        elif pa.types.is_string(field.type):
            row[field.name] = "x"
        elif pa.types.is_boolean(field.type):
            row[field.name] = False
        elif pa.types.is_integer(field.type):
            row[field.name] = int(value)
        else:
            row[field.name] = float(value)
    return row


def fake_tables(job: JobSpec, n_vehicles: int = 3, value: float = 1.0) -> dict[str, pa.Table]:
    """Schema-conforming episodes, vehicles, flows and trust tables for one job."""
    job_id = job.job_id
    episodes = [_row(EPISODES_SCHEMA, job_id, value, scenario_hash=job.scenario_hash, code_version=job.code_version,
                     n_vehicles=n_vehicles, n_vehicles_hv=n_vehicles, n_vehicles_cav=0)]
    vehicles = [_row(VEHICLES_SCHEMA, job_id, value, vehicle_id=f"v{i}") for i in range(n_vehicles)]
    flows = [_row(FLOWS_SCHEMA, job_id, value, begin_s=60.0 * i, end_s=60.0 * (i + 1)) for i in range(2)]
    trust = [_row(TRUST_SCHEMA, job_id, value, begin_s=60.0 * i, end_s=60.0 * (i + 1)) for i in range(2)]
    return {
        "episodes": pa.Table.from_pylist(episodes, schema=EPISODES_SCHEMA),
        "vehicles": pa.Table.from_pylist(vehicles, schema=VEHICLES_SCHEMA),
        "flows": pa.Table.from_pylist(flows, schema=FLOWS_SCHEMA),
        "trust": pa.Table.from_pylist(trust, schema=TRUST_SCHEMA),
    }


# Every episode stand-in takes the keyword `run_episode` takes: episode_fn(job, wall_budget_s=None).


def ok_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    return fake_tables(job)


class UnpicklableError(RuntimeError):
    """Like a libsumo exception: it holds a handle that cannot cross a process boundary."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.handle = threading.Lock()


def flaky_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Fails, with an unpicklable exception, for every job of FAILING_SEED."""
    if job.seed == FAILING_SEED:
        raise UnpicklableError(f"simulated SUMO crash in seed {job.seed}")
    return fake_tables(job)


def must_not_run(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    raise AssertionError(f"job {job.job_id} was run although it is finished")


def _state_dir() -> Path:
    path = Path(os.environ[STATE_ENV])
    path.mkdir(parents=True, exist_ok=True)
    return path


def killer_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """The worker dies under every job of FAILING_SEED: SIGKILL, as the OOM killer does."""
    if job.seed == FAILING_SEED:
        os.kill(os.getpid(), signal.SIGKILL)
    return fake_tables(job)


def segfault_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """A genuine segmentation fault (a NULL read) under every job of FAILING_SEED."""
    if job.seed == FAILING_SEED:
        ctypes.string_at(0)
    return fake_tables(job)


def fails_once_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Each job fails on its first attempt and succeeds on the next (markers under STATE_ENV)."""
    marker = _state_dir() / f"{job.job_id}.tried"
    if not marker.exists():
        marker.write_text("1")
        raise RuntimeError(f"first attempt of {job.job_id} fails")
    return fake_tables(job)


def dies_once_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """The worker dies (SIGKILL) on the first attempt of each FAILING_SEED job, then the job succeeds."""
    marker = _state_dir() / f"{job.job_id}.died"
    if job.seed == FAILING_SEED and not marker.exists():
        marker.write_text("1")
        os.kill(os.getpid(), signal.SIGKILL)
    return fake_tables(job)


def budget_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Fails, naming the budget it was given, when one is given: proves --job-timeout reaches the episode."""
    if wall_budget_s is not None:
        raise RuntimeError(f"wall-clock budget of {wall_budget_s:g} s exceeded")
    return fake_tables(job)


def freezing_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Seed 0 finishes at once; every other job freezes half-way through writing its vehicles file.

    The frozen job holds a genuine temporary file of the atomic writer (in the
    results folder named by OUT_ENV) and leaves `<pid>.holding` under STATE_ENV.
    """
    if job.seed == 0:
        return fake_tables(job)
    from trustmarl_cli.files import atomic_write
    from trustmarl_cli.run import store

    path = store.table_path(Path(os.environ[OUT_ENV]), "vehicles", job)

    def write_half_then_hold(handle) -> None:
        handle.write(b"PAR1" + b"\0" * 4096)
        handle.flush()
        (_state_dir() / f"{os.getpid()}.holding").write_text(job.job_id)
        while True:
            time.sleep(1)

    atomic_write(path, write_half_then_hold)
    raise AssertionError("unreachable")


def _hold_forever(signal_file: Path) -> None:
    signal_file.write_text(str(os.getpid()))
    while True:
        time.sleep(1)


def writer_main(out_dir: str, target_table: str, signal_file: str) -> None:
    """Write one job's tables, but freeze while `target_table` is half-written, waiting for SIGKILL.

    The freeze happens inside the fsync of the temporary file, after truncating
    it to half its size: a genuine partial file exists at the moment of the kill.
    """
    from trustmarl_cli.run import store

    real_fsync = os.fsync

    def fsync_then_hold(fd: int) -> None:
        name = os.readlink(f"/proc/self/fd/{fd}")
        if name.endswith(".tmp") and f"/{target_table}/" in name:
            os.ftruncate(fd, os.fstat(fd).st_size // 2)
            _hold_forever(Path(signal_file))
        real_fsync(fd)

    os.fsync = fsync_then_hold
    job = make_job()
    store.write_job_tables(Path(out_dir), job, fake_tables(job, n_vehicles=2_000))


if __name__ == "__main__":
    writer_main(*sys.argv[1:4])


def freezing_run(tmp_path: Path, name: str) -> tuple[Path, Path, Path, dict[str, str]]:
    """A three-job matrix whose seeds 1 and 2 freeze half-way through a file (`freezing_episode`), and the
    environment a `trustmarl run` subprocess needs for it: (matrix, out_dir, state_dir, env)."""
    from trustmarl_cli.run.job import EPISODE_FN_ENV

    out_dir, state = tmp_path / "out", tmp_path / "state"
    matrix = tmp_path / "m.yaml"
    matrix.write_text(
        f"name: {name}\nmethods: [human]\npenetrations: [0]\ndensities: [300]\nseeds: [0, 1, 2]\n"
        "scenario: {warmup_s: 10, duration_s: 20}\n"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
        EPISODE_FN_ENV: "fakes:freezing_episode",
        STATE_ENV: str(state),
        OUT_ENV: str(out_dir),
    }
    return matrix, out_dir, state, env


def wait_until_frozen(child, state: Path, out_dir: Path, timeout_s: float = 60.0) -> None:
    """Block until a `freezing_run` has its seed 0 published and seeds 1 and 2 frozen mid-write."""
    deadline = time.monotonic() + timeout_s
    while len(list(state.glob("*.holding"))) < 2 or not list((out_dir / "episodes").rglob("*.parquet")):
        assert child.poll() is None, child.communicate()
        assert time.monotonic() < deadline, "the jobs never reached their write"
        time.sleep(0.05)
