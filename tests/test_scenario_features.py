"""Time-varying demand (Figure 6) and the penetration schedule (Table 4): validation, hashing, planning, SUMO.

The statistical checks compare counts with their Poisson/binomial expectation
at 4-5 standard deviations, on profiles where ignoring the feature (a
constant rate, a constant CAV share) misses by far more.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from trustmarl_cli.errors import SpecError
from trustmarl_cli.run import store
from trustmarl_cli.episode.loop import plan_job_demand
from trustmarl_cli.run.executor import execute_job
from trustmarl_cli.spec import load_matrix
from trustmarl_cli.spec.models import DemandProfileSpec, GeometrySpec, JobSpec, ScenarioSpec
from trustmarl_cli.traffic.demand import cumulative_vehicles, penetration_at, profile_arrivals

MATRIX_HEAD = "name: m\nmethods: [human]\npenetrations: [70]\ndensities: [1250]\nseeds: [0]\n"


def load_scenario(tmp_path: Path, scenario_yaml: str):
    path = tmp_path / "m.yaml"
    path.write_text(MATRIX_HEAD + "scenario:\n" + scenario_yaml)
    return load_matrix(path)


# ---- validation -------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("scenario_yaml", "message"), [
    ("  demand_profile: {mainline: [[0, 400], [3600, 1000], [3000, 800]], ramp: [[0, 100]]}\n",
     "scenario.demand_profile.mainline[2].time_s: must be greater than the previous time_s (3600)"),
    ("  demand_profile: {mainline: [[0, 400]], ramp: [{time_s: 60, veh_per_h: 100}]}\n",
     "scenario.demand_profile.ramp[0].time_s: the first point must be at time_s 0"),
    ("  demand_profile: {mainline: [[0, 400], [60, -5]], ramp: [[0, 100]]}\n",
     "scenario.demand_profile.mainline[1].veh_per_h: Input should be greater than or equal to 0"),
    ("  demand_profile: {mainline: [[0, 0]], ramp: [[0, 0]]}\n",
     "scenario.demand_profile: Value error, every rate is 0: the profile has no demand"),
    ("  demand_profile: {mainline: [[0, 400]], ramp: [[0, 100]], interpolation: cubic}\n",
     "scenario.demand_profile.interpolation: Input should be 'linear' or 'step'"),
    ("  demand_profile: {mainline: [[0, 400]]}\n", "scenario.demand_profile.ramp: Field required"),
    ("  penetration_schedule: [[1800, 30], [1800, 0]]\n",
     "scenario.penetration_schedule[1].time_s: must be greater than the previous time_s (1800)"),
    ("  penetration_schedule: [[1800, 130]]\n",
     "scenario.penetration_schedule[0].penetration_pct: Input should be less than or equal to 100"),
    ("  penetration_schedule: [{time_s: 0, penetration_pct: 30}]\n",
     "scenario.penetration_schedule[0].time_s: Input should be greater than 0"),
    ("  penetration_schedule: [{time_s: 60, share: 30}]\n", "scenario.penetration_schedule[0].share: Extra inputs"),
])
def test_bad_profiles_and_schedules_are_one_line_errors_naming_the_field(tmp_path, scenario_yaml, message):
    with pytest.raises(SpecError) as caught:
        load_scenario(tmp_path, scenario_yaml)
    text = str(caught.value)
    assert "\n" not in text
    assert message in text, text


def test_points_as_pairs_or_mappings_are_the_same_spec(tmp_path):
    pairs = load_scenario(tmp_path, "  demand_profile: {mainline: [[0, 400], [3600, 1000]], ramp: [[0, 100]]}\n"
                                    "  penetration_schedule: [[1800, 30]]\n")
    maps = load_scenario(tmp_path, "  demand_profile:\n"
                                   "    mainline: [{time_s: 0, veh_per_h: 400}, {time_s: 3600, veh_per_h: 1000}]\n"
                                   "    ramp: [{time_s: 0, veh_per_h: 100}]\n"
                                   "  penetration_schedule: [{time_s: 1800, penetration_pct: 30}]\n")
    assert pairs == maps
    assert pairs.scenario.demand_profile.peak_total_vph == 1100.0


# ---- identity -----------------------------------------------------------------------------------------------

def job(scenario: ScenarioSpec, **fields) -> JobSpec:
    values = dict(method="human", penetration=70, density=1250, seed=3, scenario=scenario, code_version="t")
    return JobSpec(**(values | fields))


PROFILE = DemandProfileSpec(mainline=[(0, 400), (3600, 1000)], ramp=[(0, 100), (3600, 250)])


def test_both_features_enter_the_hash_and_unused_ones_leave_it_as_it_was():
    plain = job(ScenarioSpec())
    assert "demand_profile" not in plain.model_dump()["scenario"]
    assert "penetration_schedule" not in plain.model_dump()["scenario"]
    # The id a spec had before these fields existed (the scenario dump without them).
    assert plain.job_id == job(ScenarioSpec()).job_id
    variants = [job(ScenarioSpec(demand_profile=PROFILE)),
                job(ScenarioSpec(demand_profile=PROFILE.model_copy(update={"interpolation": "step"}))),
                job(ScenarioSpec(penetration_schedule=[(1800, 30)])),
                job(ScenarioSpec(penetration_schedule=[(1800, 20)]))]
    ids = {plain.job_id, *(v.job_id for v in variants)}
    assert len(ids) == 5
    for variant in variants:  # a job's spec written to _jobs/ reads back to the same id
        assert JobSpec.model_validate_json(variant.model_dump_json()).job_id == variant.job_id


# ---- planning: the arrival process --------------------------------------------------------------------------

TIMES = np.array([0.0, 600.0, 1200.0, 1800.0])
RATES = np.array([0.0, 1800.0, 1800.0, 300.0])  # veh/h: a ramp up, a plateau, a ramp down, then held


def test_cumulative_vehicles_integrates_the_profile():
    at = np.array([0.0, 300.0, 600.0, 1200.0, 1500.0, 1800.0, 2400.0])
    linear = cumulative_vehicles(TIMES, RATES, at, "linear")
    # rate/3600 per second: triangle 0..600 s = 150 veh; plateau 300 veh; trapezoid (1800+300)/2 veh/h over 600 s
    assert linear == pytest.approx([0.0, 37.5, 150.0, 450.0, 450.0 + 118.75, 625.0, 675.0])
    step = cumulative_vehicles(TIMES, RATES, at, "step")
    assert step == pytest.approx([0.0, 0.0, 0.0, 300.0, 450.0, 600.0, 650.0])


@pytest.mark.parametrize("interpolation", ["linear", "step"])
def test_arrivals_follow_the_profile(interpolation):
    # 400 replications: about 270,000 arrivals; each 300 s bin within 5 sd of the expectation.
    rng = np.random.default_rng(12)
    arrivals = np.concatenate([profile_arrivals(rng, TIMES, RATES, 2400.0, interpolation) for _ in range(400)])
    assert arrivals.min() >= 0.0 and arrivals.max() < 2400.0
    edges = np.arange(0.0, 2401.0, 300.0)
    counts = np.histogram(arrivals, edges)[0]
    expected = 400 * np.diff(cumulative_vehicles(TIMES, RATES, edges, interpolation))
    assert np.all(np.abs(counts - expected) <= 5 * np.sqrt(expected) + 1e-9), (counts, expected)
    # Poisson: the number of arrivals of one replication varies like its mean
    totals = [profile_arrivals(rng, TIMES, RATES, 2400.0, interpolation).size for _ in range(400)]
    mean = cumulative_vehicles(TIMES, RATES, np.array([2400.0]), interpolation)[0]
    assert np.mean(totals) == pytest.approx(mean, rel=0.02)
    assert np.var(totals) == pytest.approx(mean, rel=0.25)


def test_profile_scales_to_the_jobs_density_and_sets_the_split():
    scenario = ScenarioSpec(demand_profile=PROFILE, warmup_s=0, duration_s=7200, ramp_share=0.5)
    counts = {}
    for density in (1250, 2500):  # 1,250 veh/h is the profile's own peak total (1,000 + 250 at 3,600 s)
        plans = [plan_job_demand(job(scenario, density=density, seed=s), 7200.0) for s in range(20)]
        counts[density] = (sum(int((~p.is_ramp).sum()) for p in plans), sum(int(p.is_ramp.sum()) for p in plans))
    # 20 x (mainline: 0-1 h 700 veh/h average, then 1000 => 1700 veh; ramp: 175 + 250 = 425 veh)
    for density, factor in ((1250, 1.0), (2500, 2.0)):
        for got, expected in zip(counts[density], (20 * 1700 * factor, 20 * 425 * factor)):
            assert abs(got - expected) <= 5 * math.sqrt(expected), (density, got, expected)


def test_common_random_numbers_with_a_profile_and_a_schedule():
    scenario = ScenarioSpec(demand_profile=PROFILE, penetration_schedule=[(1800, 30)])
    a = plan_job_demand(job(scenario, method="rule-based"), 3600.0)
    b = plan_job_demand(job(scenario, method="trust-sensitive-hv"), 3600.0)
    assert a.vehicle_id == b.vehicle_id and np.array_equal(a.depart_s, b.depart_s)
    assert np.array_equal(a.is_cav, b.is_cav)

    # The schedule changes types only: same arrivals and drivers; before the step the types are those
    # of the job's penetration, after it those of 30 %, and the CAVs at 30 % are a subset of those at 70 %.
    no_step = plan_job_demand(job(scenario.model_copy(update={"penetration_schedule": ()})), 3600.0)
    at_30 = plan_job_demand(job(scenario.model_copy(update={"penetration_schedule": ()}), penetration=30), 3600.0)
    assert np.array_equal(a.depart_s, no_step.depart_s)
    humans = ~a.is_cav & ~no_step.is_cav  # every vehicle draws human traits whatever its type
    assert np.array_equal(a.traits.desired_speed[humans], no_step.traits.desired_speed[humans])
    early = a.depart_s < 1800
    assert np.array_equal(a.is_cav[early], no_step.is_cav[early])
    assert np.array_equal(a.is_cav[~early], at_30.is_cav[~early])
    assert not np.any(at_30.is_cav & ~no_step.is_cav)


def test_penetration_at_applies_each_step_from_its_time_on():
    schedule = ScenarioSpec(penetration_schedule=[(100, 30), (200, 0)]).penetration_schedule
    shares = penetration_at(np.array([0.0, 99.9, 100.0, 150.0, 200.0, 999.0]), 70.0, schedule)
    assert shares.tolist() == [70.0, 70.0, 30.0, 30.0, 0.0, 0.0]


# ---- a short real SUMO run -----------------------------------------------------------------------------------

SHORT = ScenarioSpec(
    geometry=GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300),
    warmup_s=0, duration_s=900, max_drain_s=300,
    # mainline up to 2,000 veh/h and down again; the ramp down to nothing and back (peak total 2,000 at 450 s)
    demand_profile=DemandProfileSpec(mainline=[(0, 0), (450, 2000), (900, 200)],
                                     ramp=[(0, 1200), (450, 0), (900, 800)]),
    penetration_schedule=[(450, 10)],
)
CHI2_6DF_9999 = 27.86  # 99.99 % quantile of chi-square with 6 degrees of freedom (6 bins, nothing fitted)


def chi2(observed: np.ndarray, expected: np.ndarray) -> float:
    return float(np.sum((observed - expected) ** 2 / expected))


def test_departures_and_cav_shares_in_sumo_follow_the_profile_and_the_schedule(tmp_path):
    spec = JobSpec(method="human", penetration=90, density=2000, seed=5, scenario=SHORT, code_version="test")
    assert execute_job(spec, tmp_path).ok
    vehicles = pq.read_table(store.table_path(tmp_path, "vehicles", spec)).to_pandas()
    edges = np.arange(0.0, 901.0, 150.0)
    for origin in ("mainline", "ramp"):
        points = getattr(SHORT.demand_profile, origin)
        times = np.array([p.time_s for p in points])
        rates = np.array([p.veh_per_h for p in points])
        expected = np.diff(cumulative_vehicles(times, rates, edges, "linear"))
        counts = np.histogram(vehicles.depart_s[vehicles.origin == origin], edges)[0]
        # SUMO's actual departures per 150 s fit the profile (Poisson, chi-square at 99.99 %) ...
        assert chi2(counts, expected) < CHI2_6DF_9999, (origin, counts, expected)
        # ... and reject a constant rate with the same total at the same level
        assert chi2(counts, np.full(expected.size, counts.mean())) > CHI2_6DF_9999, (origin, counts)
    # CAV shares: 90 % of those departing before 450 s, 10 % after (about 200 and 170 vehicles), within 4 sd
    for part, share in ((vehicles.depart_s < 450.0, 0.9), (vehicles.depart_s >= 451.0, 0.1)):
        n = int(part.sum())
        cav_share = float((vehicles.vtype[part] == "cav").mean())
        assert n > 100
        assert abs(cav_share - share) <= 4 * math.sqrt(share * (1 - share) / n), (share, cav_share, n)
