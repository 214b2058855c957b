"""Short real SUMO episodes (libsumo) on a 1.5 km network."""

import numpy as np
import pytest

from trustmarl_cli.run.episode import run_episode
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
