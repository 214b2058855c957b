"""`Fleet.driver_params`: each vehicle's traits and its style's yielding, CAVs yielding as normal drivers."""

from __future__ import annotations

import numpy as np

from trustmarl_cli import __version__
from trustmarl_cli.episode.fleet import CAV_YIELD_STYLE, Fleet
from trustmarl_cli.episode.loop import plan_job_demand
from trustmarl_cli.spec import JobSpec, ScenarioSpec
from trustmarl_cli.traffic.drivers import CAV_STYLE, STYLES


def test_driver_params_are_each_slots_traits_and_its_styles_yielding():
    job = JobSpec(method="human", penetration=40.0, density=1200.0, seed=3, code_version=__version__,
                  scenario=ScenarioSpec(warmup_s=60.0, duration_s=300.0, max_drain_s=0.0))
    plan = plan_job_demand(job, 360.0)
    population = job.scenario.drivers
    fleet = Fleet(plan, population)
    slots = np.random.default_rng(0).permutation(plan.size)[: plan.size // 2]
    params = fleet.driver_params(slots)
    traits = plan.traits
    for name in ("desired_speed", "time_headway", "max_accel", "politeness"):
        assert np.array_equal(getattr(params, name), getattr(traits, name)[slots]), name
    style_names = [CAV_YIELD_STYLE if code == CAV_STYLE else STYLES[code] for code in traits.style[slots]]
    yield_from = [population.styles[name].yield_from_m for name in style_names]
    assert np.array_equal(params.yield_from_m, np.array([np.nan if v is None else v for v in yield_from]),
                          equal_nan=True)
    assert params.closes_gaps.dtype == bool
    assert params.closes_gaps.tolist() == [population.styles[name].closes_gaps for name in style_names]
    assert (traits.style[slots] == CAV_STYLE).any() and len(set(style_names)) == 3
