"""Network build with netconvert, its cache, corridor coordinates and detector placement."""

import xml.etree.ElementTree as ET

import pytest

from trustmarl_cli.errors import SimulationError
from trustmarl_cli.sim.network import build_network, read_lane_geometry
from trustmarl_cli.sim.scenario import plan_detectors
from trustmarl_cli.spec import GeometrySpec

TINY = GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300)


@pytest.fixture(scope="module")
def tiny_net(tmp_path_factory):
    return build_network(TINY, tmp_path_factory.mktemp("cache"))


def test_lanes_lie_on_one_corridor_axis(tiny_net):
    lanes = read_lane_geometry(tiny_net)
    assert lanes["up_0"].x_offset_m == 0 and lanes["up_0"].length_m == pytest.approx(600)
    assert lanes["merge_0"].x_offset_m == pytest.approx(600)
    assert lanes["merge_1"].corridor_lane == 1 and lanes["up_0"].corridor_lane == 1
    assert lanes["exit_0"].x_offset_m == pytest.approx(600 + TINY.accel_lane_length_m)
    assert lanes["ramp_0"].x_offset_m + lanes["ramp_0"].length_m == pytest.approx(600)
    assert lanes["ramp_0"].corridor_lane == 0 == lanes["merge_0"].corridor_lane
    total = lanes["down_1"].x_offset_m + lanes["down_1"].length_m
    assert total == pytest.approx(TINY.mainline_length_m)


def test_acceleration_lane_is_a_dead_end_and_speeds_follow_the_spec(tiny_net):
    root = ET.parse(tiny_net).getroot()
    from_merge_0 = [c for c in root.iter("connection") if c.get("from") == "merge" and c.get("fromLane") == "0"]
    assert from_merge_0 == []
    lanes = {lane.get("id"): lane for lane in root.iter("lane")}
    assert float(lanes["ramp_0"].get("speed")) == pytest.approx(22.2)
    assert float(lanes["up_1"].get("speed")) == pytest.approx(33.3)
    assert float(lanes["up_1"].get("width")) == pytest.approx(3.75)


def test_network_is_cached_by_content(tmp_path):
    first = build_network(TINY, tmp_path)
    stamp = first.stat().st_mtime_ns
    assert build_network(TINY, tmp_path) == first
    assert first.stat().st_mtime_ns == stamp  # reused, not rebuilt
    other = build_network(TINY.model_copy(update={"accel_lane_length_m": 300.0}), tmp_path)
    assert other != first


def test_missing_network_source_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("TRUSTMARL_NETWORKS_DIR", str(tmp_path))
    with pytest.raises(SimulationError, match="onramp.nod.xml"):
        build_network(TINY, tmp_path / "cache")


def test_loops_every_spacing_on_every_lane_and_four_groups(tiny_net):
    lanes = read_lane_geometry(tiny_net)
    detectors = plan_detectors(lanes, 250.0)
    grid = [d for d in detectors if not d.group]
    up_lane0 = sorted(d.position_m for d in grid if d.lane_id == "up_0")
    assert up_lane0 == [250.0, 500.0]
    left_lane_x = sorted(lanes[d.lane_id].x_offset_m + d.position_m for d in grid if lanes[d.lane_id].corridor_lane == 2)
    assert left_lane_x == [250.0, 500.0, 750.0, 1000.0, 1250.0]  # across up, merge, exit and down
    groups = {d.group for d in detectors if d.group}
    assert groups == {"upstream", "bottleneck", "ramp", "downstream"}
    for d in detectors:
        assert 0 < d.position_m < lanes[d.lane_id].length_m
