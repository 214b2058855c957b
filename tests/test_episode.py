"""Short real SUMO episodes (libsumo) on a 1.5 km network."""

import numpy as np
import pyarrow as pa
import pytest

from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.spec import DriverPopulationSpec, GeometrySpec, JobSpec, ScenarioSpec

TINY = GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300)


def _job(method="human", penetration=0.0, density=600.0, seed=0, **scenario):
    settings = dict(geometry=TINY, warmup_s=60, duration_s=600, max_drain_s=200)
    settings.update(scenario)
    return JobSpec(method=method, penetration=penetration, density=density, seed=seed,
                   scenario=ScenarioSpec(**settings), code_version="test")


def _single_style(style: str) -> DriverPopulationSpec:
    styles = DriverPopulationSpec().styles
    return DriverPopulationSpec(styles={name: spec.model_copy(update={"share": float(name == style)})
                                        for name, spec in styles.items()})


@pytest.fixture(scope="module")
def low_density():
    return run_episode(_job(density=300))


def test_episode_produces_vehicles_merges_and_flows(low_density):
    episode = low_density["episodes"].to_pylist()[0]
    vehicles = low_density["vehicles"].to_pandas()
    flows = low_density["flows"].to_pandas()
    assert 20 <= episode["n_vehicles"] <= 90  # 300 veh/h over 600 s is 50 expected
    assert episode["n_merges"] == int((vehicles.origin == "ramp").sum())  # every ramp vehicle merged
    assert episode["n_teleports"] == 0 and episode["n_collisions"] == 0
    assert vehicles.finished.all()
    ramp = vehicles[vehicles.origin == "ramp"]
    assert ramp.merge_position_m.between(0, TINY.accel_lane_length_m).all()
    assert set(flows.group) == {"upstream", "bottleneck", "ramp", "downstream"}
    bottleneck = flows[flows.group == "bottleneck"]
    assert bottleneck.flow_vph.mean() == pytest.approx(300, rel=0.5)
    assert flows.mean_speed_mps.dropna().between(15, 36).all()
    assert episode["mainline_throughput_vph"] > 0


def test_low_density_travel_time_is_close_to_free_flow(low_density):
    vehicles = low_density["vehicles"].to_pandas()
    mainline = vehicles[vehicles.origin == "mainline"]
    # free flow = route length / desired speed; desired speeds are the drivers' own traits,
    # so compare against the population mean (about 30 m/s)
    free_flow_s = (TINY.mainline_length_m - 5.0) / 30.0
    assert mainline.travel_time_s.mean() == pytest.approx(free_flow_s, rel=0.06)


NEW_VEHICLE_COLUMNS = ("free_flow_time_s", "delay_s", "rms_jerk_mps3", "merge_zone_jerk_mps3",
                       "merge_zone_rms_jerk_mps3", "merge_zone_time_s")
NEW_EPISODE_COLUMNS = ("mean_delay_s", "mean_delay_hv_s", "mean_delay_cav_s", "mean_delay_ramp_s", "p95_delay_s",
                       "mean_rms_jerk_mps3", "mean_merge_zone_jerk_mps3", "mean_merge_zone_rms_jerk_mps3",
                       "mean_merge_zone_time_s")
ZONE_LENGTH_M = 100.0 + TINY.accel_lane_length_m + TINY.merge_exit_length_m  # 550 m


def test_jerk_and_merge_zone_readings(low_density):
    for table, names in (("vehicles", NEW_VEHICLE_COLUMNS), ("episodes", NEW_EPISODE_COLUMNS)):
        schema = low_density[table].schema
        assert all(schema.field(name).type == pa.float64() for name in names)
    vehicles = low_density["vehicles"].to_pandas()
    assert vehicles.finished.all()
    assert (vehicles.rms_jerk_mps3 >= vehicles.mean_abs_jerk_mps3 - 1e-9).all()
    assert (vehicles.rms_jerk_mps3 > 3 * vehicles.mean_abs_jerk_mps3).mean() > 0.9  # few sharp changes dominate
    # every finished vehicle crossed the 550 m zone, at 20-33.3 m/s when it flows freely
    assert vehicles.merge_zone_jerk_mps3.notna().all()
    assert (vehicles.merge_zone_rms_jerk_mps3 >= vehicles.merge_zone_jerk_mps3 - 1e-9).all()
    assert (vehicles.merge_zone_time_s > ZONE_LENGTH_M / 33.4).all()
    mainline = vehicles[vehicles.origin == "mainline"]
    assert mainline.merge_zone_time_s.median() == pytest.approx(ZONE_LENGTH_M / 30.0, rel=0.08)
    episode = low_density["episodes"].to_pylist()[0]
    assert episode["mean_merge_zone_rms_jerk_mps3"] == pytest.approx(vehicles.merge_zone_rms_jerk_mps3.mean())


def test_delay_is_zero_in_free_flow_and_grows_with_the_merge_wait(low_density):
    vehicles = low_density["vehicles"].to_pandas()
    assert (vehicles.delay_s >= -0.2).all()  # never faster than the own free flow (up to a 0.1 s step)
    mainline = vehicles[vehicles.origin == "mainline"]
    assert mainline.delay_s.min() < 0.3 and mainline.delay_s.median() < 2.0  # an open road costs nothing
    ramp = vehicles[vehicles.origin == "ramp"]
    assert (ramp.delay_s > 1.0).all()  # accelerating from the 22.2 m/s ramp limit takes time
    waited = ramp.merge_wait_s > ramp.merge_wait_s.median()
    assert ramp.delay_s[waited].mean() > ramp.delay_s[~waited].mean() + 1.0
    episode = low_density["episodes"].to_pylist()[0]
    assert episode["mean_delay_s"] == pytest.approx(vehicles.delay_s.mean())
    assert episode["mean_delay_ramp_s"] == pytest.approx(ramp.delay_s.mean())
    assert episode["p95_delay_s"] >= episode["mean_delay_s"]


def test_warmup_is_excluded(low_density):
    vehicles = low_density["vehicles"].to_pandas()
    assert (vehicles.depart_s >= 60).all() and (vehicles.depart_s < 660).all()


def test_aggressive_drivers_yield_less_than_cooperative_ones():
    rates, waits = {}, {}
    for style in ("cooperative", "aggressive"):
        tables = run_episode(_job(density=1200, duration_s=900, drivers=_single_style(style)))
        vehicles = tables["vehicles"].to_pandas()
        mainline = vehicles[vehicles.origin == "mainline"]
        rates[style] = mainline.n_yields.sum() / mainline.n_merge_encounters.sum()
        waits[style] = tables["episodes"].to_pylist()[0]["mean_merge_wait_s"]
        assert mainline.n_merge_encounters.sum() >= 30  # enough encounters to compare
    assert rates["cooperative"] > rates["aggressive"] + 0.25
    assert waits["aggressive"] > waits["cooperative"]


def test_rule_based_runs_with_cavs_and_controls_them():
    human = run_episode(_job(method="human", penetration=100, density=900))
    rule = run_episode(_job(method="rule-based", penetration=100, density=900))
    for tables in (human, rule):
        episode = tables["episodes"].to_pylist()[0]
        assert episode["n_vehicles_cav"] == episode["n_vehicles"] > 0
        assert episode["n_teleports"] == 0
        assert episode["n_merges"] > 5
    # same arrivals (common random numbers), different control: the CAV trajectories differ
    jerk = [t["vehicles"].to_pandas().mean_abs_jerk_mps3.to_numpy() for t in (human, rule)]
    assert jerk[0].shape == jerk[1].shape
    assert not np.allclose(jerk[0], jerk[1])
