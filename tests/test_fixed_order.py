"""`scenario.policy_arithmetic: fixed-order` gives a learned run the same bits under any BLAS kernel and any CPU
target numba compiles for; `blas` does not (docs/decisions/scaleout.md, 'Determinism: what seeds what').

This machine stands in for others by forcing OpenBLAS's kernel (`OPENBLAS_CORETYPE`, read when numpy loads) and
numba's target (`NUMBA_CPU_NAME`) in subprocesses. Prescott (SSE3) and Sandybridge (AVX) run on any x86-64 CPU that
runs AVX code, so the test needs no particular machine.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from test_determinism import TINY, content_hash
from trustmarl_cli.learn.fixed_order_loop import product
from trustmarl_cli.metrics.authority import AuthorityCounts
from trustmarl_cli.spec.models import JobSpec

KERNELS = ("Prescott", "Sandybridge")


def _in_order(a: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The reference: the sum over k in index order, one elementwise IEEE multiply and add per term."""
    out = np.zeros((a.shape[0], w.shape[1]), dtype=np.result_type(a, w))
    for k in range(a.shape[1]):
        out = out + a[:, k:k + 1] * w[k]
    return out


@pytest.mark.parametrize("shape", [(1, 1, 1), (24, 64, 256), (7, 43, 256), (0, 64, 5), (3, 64, 5)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_fixed_order_product_is_the_in_order_sum_bit_for_bit_and_close_to_blas(shape, dtype):
    n, depth, width = shape
    rng = np.random.default_rng(n * 1000 + depth)
    a, w = rng.standard_normal((n, depth)).astype(dtype), rng.standard_normal((depth, width)).astype(dtype)
    mine = product(a, w)
    assert mine.dtype == dtype and mine.shape == (n, width)
    assert np.array_equal(mine, _in_order(a, w))
    tolerance = 1e-4 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(mine, a @ w, rtol=tolerance, atol=tolerance * depth)
    strided = np.asfortranarray(a)  # any memory layout, the same sums
    assert np.array_equal(product(strided, w), mine)


FORWARD = """
import hashlib, json, sys
import numpy as np
from trustmarl_cli.learn.policy import PolicyRunner
from trustmarl_cli.control.learned import default_policy_path

out = {}
for arithmetic in ("blas", "fixed-order"):
    runner = PolicyRunner.from_checkpoint(default_policy_path("trust-marl"), arithmetic=arithmetic)
    rng = np.random.default_rng(0)
    digest = hashlib.sha256()
    for step in range(12):  # past the k = 10 window, agents coming and going
        slots = np.flatnonzero(rng.random(30) < 0.8)
        obs = rng.standard_normal((slots.size, runner.layout.dim)).astype(np.float32)
        lateral, accel = runner.act(slots, obs, np.ones((slots.size, 3), bool))
        digest.update(lateral.tobytes() + accel.tobytes())
    out[arithmetic] = digest.hexdigest()
print(json.dumps(out))
"""


def _run(code: str, *args: str, **env: str) -> str:
    """`code` in a fresh Python with `args` as sys.argv[1:] and `env` added: its stdout."""
    result = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300,
                            env={**os.environ, **env})
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def test_the_policy_forward_in_fixed_order_is_the_same_under_every_blas_kernel_and_cpu_target():
    runs = {(kernel, cpu): json.loads(_run(FORWARD, OPENBLAS_CORETYPE=kernel, NUMBA_CPU_NAME=cpu).splitlines()[-1])
            for kernel, cpu in ((KERNELS[0], "generic"), (KERNELS[1], "host"))}
    assert len({run["fixed-order"] for run in runs.values()}) == 1, runs
    if platform.machine() in ("x86_64", "AMD64"):  # the kernels are OpenBLAS's x86 ones: they must move blas
        assert len({run["blas"] for run in runs.values()}) == 2, runs


EPISODE = """
import sys
from pathlib import Path
from trustmarl_cli.run.executor import execute_job
from trustmarl_cli.spec.models import JobSpec

assert execute_job(JobSpec.model_validate_json(sys.argv[1]), Path(sys.argv[2])).ok
"""


def test_a_fixed_order_learned_episode_has_the_same_content_under_two_blas_kernels(tmp_path):
    job = JobSpec(method="trust-marl", penetration=70, density=1800, seed=3, code_version="test",
                  scenario=TINY.model_copy(update={"policy_arithmetic": "fixed-order"}))
    for kernel in KERNELS:
        _run(EPISODE, job.model_dump_json(), str(tmp_path / kernel), OPENBLAS_CORETYPE=kernel)
    hashes = {kernel: content_hash(tmp_path / kernel, job, footer=False) for kernel in KERNELS}
    assert len(set(hashes.values())) == 1, hashes


def test_the_authority_sum_of_squares_is_numpys_own_sum_in_fixed_order():
    deviation = np.random.default_rng(4).standard_normal(23)
    counts = {fixed: AuthorityCounts(warmup_s=0.0, end_s=10.0, fixed_order=fixed) for fixed in (False, True)}
    for item in counts.values():
        item.add_realised(1.0, deviation, np.zeros_like(deviation))
    assert counts[True].window.squared_deviation == float(np.sum(deviation * deviation))
    assert counts[False].window.squared_deviation == float(deviation @ deviation)
    assert counts[True].window.squared_deviation == pytest.approx(counts[False].window.squared_deviation, rel=1e-12)


def test_blas_is_left_out_of_the_job_spec_fixed_order_enters_the_job_id_and_a_bad_value_names_the_field(tmp_path):
    from trustmarl_cli.errors import SpecError
    from trustmarl_cli.spec import load_matrix
    from trustmarl_cli.spec.models import ScenarioSpec

    def job(scenario: ScenarioSpec) -> JobSpec:
        return JobSpec(method="trust-marl", penetration=70, density=900, seed=3, scenario=scenario, code_version="t")

    blas = ScenarioSpec(policy_arithmetic="blas")
    assert "policy_arithmetic" not in blas.model_dump(mode="json")  # every job id from before it is unchanged
    assert job(blas).job_id == job(ScenarioSpec()).job_id
    assert job(ScenarioSpec(policy_arithmetic="fixed-order")).job_id != job(blas).job_id
    path = tmp_path / "m.yaml"
    path.write_text("name: m\nmethods: [trust-marl]\npenetrations: [70]\ndensities: [900]\nseeds: [0]\n"
                    "scenario:\n  policy_arithmetic: fixed_order\n")
    with pytest.raises(SpecError) as caught:
        load_matrix(path)
    assert "scenario.policy_arithmetic: Input should be 'blas' or 'fixed-order'" in str(caught.value)
    assert "\n" not in str(caught.value)
