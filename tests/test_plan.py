"""Matrix expansion: the product of the axes, in order, with unique, stable, content-hashed ids."""

from __future__ import annotations

import math

import fakes
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trustmarl_cli.errors import UnknownMethodError
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.spec.models import GeometrySpec, ScenarioSpec

KNOWN = fakes.KNOWN_METHODS


def _expand(matrix, code_version="test"):
    return expand_matrix(matrix, code_version, known_methods=KNOWN)


def test_count_is_the_product_of_the_axes_in_order():
    matrix = fakes.tiny_matrix(penetrations=[0, 30, 70, 100], densities=[300, 600, 900], seeds=[0, 1, 2])
    jobs = _expand(matrix)
    assert len(jobs) == 2 * 4 * 3 * 3
    keys = [(j.method, j.penetration, j.density, j.seed) for j in jobs]
    assert keys == sorted(keys, key=lambda k: (matrix.methods.index(k[0]), k[1], k[2], k[3]))
    assert all(j.scenario == matrix.scenario and j.code_version == "test" for j in jobs)


def test_ids_are_unique_and_stable_across_calls():
    first = [j.job_id for j in _expand(fakes.tiny_matrix())]
    second = [j.job_id for j in _expand(fakes.tiny_matrix())]
    assert first == second
    assert len(set(first)) == len(first)


@pytest.mark.parametrize(
    "scenario",
    [
        ScenarioSpec(warmup_s=10, duration_s=21),
        ScenarioSpec(warmup_s=11, duration_s=20),
        ScenarioSpec(warmup_s=10, duration_s=20, ttc_conflict_s=2.0),
        ScenarioSpec(warmup_s=10, duration_s=20, geometry=GeometrySpec(accel_lane_length_m=300.0)),
    ],
)
def test_any_change_in_the_scenario_changes_every_id(scenario):
    base = {j.job_id for j in _expand(fakes.tiny_matrix())}
    changed = {j.job_id for j in _expand(fakes.tiny_matrix(scenario=scenario))}
    assert not base & changed


def test_the_code_version_is_part_of_the_id():
    assert not {j.job_id for j in _expand(fakes.tiny_matrix(), "0.1.0")} & {
        j.job_id for j in _expand(fakes.tiny_matrix(), "0.1.1")
    }


def test_unknown_method_names_its_field():
    with pytest.raises(UnknownMethodError) as info:
        _expand(fakes.tiny_matrix(methods=["human", "foo"]))
    assert str(info.value) == "methods[1]: unknown method 'foo'; known: human, rule-based"


def test_planning_imports_no_controller_or_simulator():
    import subprocess
    import sys

    code = ("import sys, trustmarl_cli.plan; "
            "bad = [m for m in sys.modules if m.startswith(('trustmarl_cli.control', 'trustmarl_cli.sim', 'libsumo'))]; "
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout


_axis = st.lists  # shorthand below


@settings(max_examples=60, deadline=None)
@given(
    methods=_axis(st.sampled_from(KNOWN), min_size=1, max_size=2, unique=True),
    penetrations=_axis(st.floats(0, 100), min_size=1, max_size=4, unique=True),
    densities=_axis(st.floats(1, 10_000), min_size=1, max_size=3, unique=True),
    seeds=_axis(st.integers(0, 2**31 - 1), min_size=1, max_size=3, unique=True),
)
def test_any_valid_matrix_expands_to_the_product_with_unique_ids(methods, penetrations, densities, seeds):
    matrix = fakes.tiny_matrix(methods=methods, penetrations=penetrations, densities=densities, seeds=seeds)
    jobs = _expand(matrix)
    assert len(jobs) == math.prod(len(a) for a in (methods, penetrations, densities, seeds))
    assert len({j.job_id for j in jobs}) == len(jobs)
    assert [j.job_id for j in _expand(matrix)] == [j.job_id for j in jobs]


def test_cost_model_reproduces_the_benched_episodes_and_scales_with_density_and_length():
    from trustmarl_cli.plan.cost import (
        JOB_OVERHEAD_S,
        METHOD_FACTORS,
        REFERENCE_EPISODE_CPU_S,
        estimate_cpu_s,
        method_factor,
    )
    from trustmarl_cli.spec.models import JobSpec

    def job(method="human", penetration=0.0, density=900.0, **scenario):
        return JobSpec(method=method, penetration=penetration, density=density, seed=0,
                       scenario=ScenarioSpec(**scenario), code_version="test")

    paper = job()  # the defaults are the paper's: 1 h + 5 h, 10 km, as bench/episode.py ran it
    assert estimate_cpu_s(paper) == pytest.approx(REFERENCE_EPISODE_CPU_S + JOB_OVERHEAD_S, rel=1e-6)
    factor = METHOD_FACTORS["trust-sensitive-hv"][0]  # measured at 70 %
    assert estimate_cpu_s(job("trust-sensitive-hv", 70.0)) == pytest.approx(
        REFERENCE_EPISODE_CPU_S * factor + JOB_OVERHEAD_S, rel=1e-6)
    assert method_factor("trust-sensitive-hv", 0.0) == 1.0  # no CAVs, no controller work
    assert method_factor("not-benched", 100.0) == 1.0
    half = estimate_cpu_s(job(density=450.0)) - JOB_OVERHEAD_S
    assert half == pytest.approx((estimate_cpu_s(paper) - JOB_OVERHEAD_S) / 2, rel=1e-6)
    short = job(geometry=GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300),
                warmup_s=60, duration_s=240, max_drain_s=120)
    assert JOB_OVERHEAD_S < estimate_cpu_s(short) < 1.0  # a tiny test episode measures 0.2-0.5 s
