"""The machine a job ran on, as far as its numbers depend on it beyond the job spec.

A learned method's policy runs its forward pass in numpy float32 on the BLAS library numpy ships (OpenBLAS), which
picks its matmul kernel by CPU; the last bit of a product, and near capacity a whole run, follows that kernel
(docs/decisions/scaleout.md, 'Determinism'). Each job records this in its episodes file's footer (run.store), and
`source.json` records the publishing machine's.
"""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path

PACKAGES = ("numpy", "numba", "torch", "eclipse-sumo", "libsumo")
ENVIRONMENT_KEY = b"trustmarl.environment"  # the episodes file's footer key (run.store writes it)


def blas_kernels() -> list[str]:
    """'<library> <version> <kernel>' of numpy's BLAS, the one a policy's forward pass runs on (numpy.libs in a
    wheel install). Other BLAS copies (SUMO's, torch's) are left out: which of them a process has loaded depends on
    what it imported, not on the machine. Without a copy inside numpy's folder (a system BLAS), every one loaded."""
    import numpy  # noqa: F401  (its BLAS must be loaded to be listed)
    from threadpoolctl import threadpool_info

    loaded = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    own = [i for i in loaded if "numpy" in str(i.get("filepath", ""))] or loaded
    return sorted({f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')}" for i in own})


def run_environment() -> dict[str, object]:
    """Python and the packages' versions, numpy's AVX/FMA CPU features and the BLAS kernels (JSON-ready)."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        features = {}
    packages = {}
    for name in PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    return {
        "python": platform.python_version(),
        "packages": packages,
        "numpy_cpu_features": sorted(k for k, on in features.items() if on and k.startswith(("AVX", "FMA"))),
        "blas": blas_kernels(),
        "machine": platform.machine(),
    }


def job_environment(episodes_file: Path) -> dict | None:
    """The machine an episodes file's job ran on (its footer), or None where it was not recorded (files written
    before 0.6.0's Table 4 rerun) or cannot be read."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        recorded = (pq.read_metadata(episodes_file).metadata or {}).get(ENVIRONMENT_KEY)
        return json.loads(recorded) if recorded else None
    except (OSError, ValueError, pa.ArrowException):
        return None
