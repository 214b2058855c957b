"""Hypothesis properties of spec validation and job expansion.

- Any valid matrix expands to the product of its axes, with unique ids that
  survive a round trip through the saved JSON spec.
- Any matrix made invalid by one mutation is rejected by `trustmarl run` with
  a spec error, before any job runs and before anything is written.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import fakes
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from trustmarl_cli import control
from trustmarl_cli.cli import app
from trustmarl_cli.errors import SpecError
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.run import executor
from trustmarl_cli.spec.models import JobSpec, MatrixSpec

_axes = st.fixed_dictionaries(
    {
        "methods": st.lists(st.sampled_from(fakes.KNOWN_METHODS), min_size=1, max_size=2, unique=True),
        "penetrations": st.lists(st.integers(0, 100), min_size=1, max_size=4, unique=True),
        "densities": st.lists(st.integers(1, 10_000), min_size=1, max_size=3, unique=True),
        "seeds": st.lists(st.integers(0, 2**31 - 1), min_size=1, max_size=3, unique=True),
    }
)
_scenario = st.fixed_dictionaries(
    {},
    optional={
        "warmup_s": st.integers(0, 3_600),
        "duration_s": st.integers(1, 18_000),
        "ramp_share": st.floats(0.05, 0.5),
        "ttc_conflict_s": st.floats(0.5, 3.0),
    },
)


@st.composite
def valid_matrices(draw) -> dict:
    return {"name": "prop", **draw(_axes), "scenario": draw(_scenario)}


@settings(max_examples=60, deadline=None)
@given(raw=valid_matrices())
def test_any_valid_matrix_expands_to_the_product_with_unique_stable_ids(raw):
    matrix = MatrixSpec.model_validate(raw)
    jobs = expand_matrix(matrix, "test", known_methods=fakes.KNOWN_METHODS)
    axes = ("methods", "penetrations", "densities", "seeds")
    assert len(jobs) == math.prod(len(raw[axis]) for axis in axes)
    ids = [job.job_id for job in jobs]
    assert len(set(ids)) == len(ids)
    assert [j.job_id for j in expand_matrix(matrix, "test", known_methods=fakes.KNOWN_METHODS)] == ids
    # The id is a pure function of the spec: the saved JSON spec gives it back.
    assert [JobSpec.model_validate_json(j.model_dump_json()).job_id for j in jobs] == ids


_MUTATIONS = {
    "penetration over 100": lambda m, v: m["penetrations"].append(100 + v),
    "negative density": lambda m, v: m["densities"].append(-v),
    "zero density": lambda m, v: m["densities"].append(0),
    "negative seed": lambda m, v: m["seeds"].append(-v),
    "empty axis": lambda m, v: m.update({("methods", "penetrations", "densities", "seeds")[v % 4]: []}),
    "duplicate seed": lambda m, v: m["seeds"].append(m["seeds"][0]),
    "unknown key": lambda m, v: m.update({f"extra_{v}": v}),
    "unknown scenario key": lambda m, v: m["scenario"].update({f"extra_{v}": v}),
    "wrong type": lambda m, v: m.update({"densities": f"lots-{v}"}),
    "unknown method": lambda m, v: m["methods"].append(f"method-{v}"),
    "bad name": lambda m, v: m.update({"name": f"../{v}"}),
    "negative warm-up": lambda m, v: m["scenario"].update({"warmup_s": -v}),
}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(raw=valid_matrices(), mutation=st.sampled_from(sorted(_MUTATIONS)), value=st.integers(1, 10**6))
def test_every_invalid_matrix_is_rejected_before_any_job_runs(raw, mutation, value, monkeypatch):
    monkeypatch.setattr(control, "available_methods", lambda: list(fakes.KNOWN_METHODS))
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:must_not_run")
    _MUTATIONS[mutation](raw, value)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "matrix.yaml").write_text(yaml.safe_dump(raw))
        result = CliRunner().invoke(app, ["run", str(root / "matrix.yaml"), "--out", str(root / "out")])
        assert result.exit_code == SpecError.exit_code, (mutation, result.output)
        assert len([line for line in result.stderr.splitlines() if line.strip()]) == 1
        assert sorted(p.name for p in root.iterdir()) == ["matrix.yaml"]
