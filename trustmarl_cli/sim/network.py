"""Build the on-ramp network with netconvert from the plain-XML sources in networks/.

A built network is cached under a content hash of everything that shapes it
(filled source files, netconvert options, SUMO version), so every job with the
same geometry shares one build and a changed source never reuses a stale one.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from trustmarl_cli.errors import SimulationError
from trustmarl_cli.spec import GeometrySpec

SOURCE_FILES = ("onramp.nod.xml", "onramp.edg.xml", "onramp.con.xml")
NETCONVERT_OPTIONS = (
    "--no-turnarounds", "true",
    "--offset.disable-normalization", "true",
    "--no-internal-links", "true",
    "--default.spreadtype", "right",
)
RAMP_ANGLE_RAD = math.radians(4.0)  # the ramp meets the mainline at a shallow angle [rad]


def sumo_home() -> Path:
    """SUMO_HOME of the eclipse-sumo wheel: no system install is ever used."""
    import sumo  # the wheel's package; importing it has no side effects

    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> Path:
    path = sumo_home() / "bin" / name
    if not path.is_file():
        raise SimulationError(f"{path}: SUMO binary missing; reinstall the eclipse-sumo wheel")
    return path


def sumo_version() -> str:
    from importlib.metadata import version

    return version("eclipse-sumo")


def network_sources_dir() -> Path:
    """networks/ of the checkout, or TRUSTMARL_NETWORKS_DIR when set."""
    override = os.environ.get("TRUSTMARL_NETWORKS_DIR")
    return Path(override) if override else Path(__file__).resolve().parents[2] / "networks"


def network_cache_dir() -> Path:
    override = os.environ.get("TRUSTMARL_CACHE_DIR")
    base = Path(override) if override else Path.home() / ".cache" / "trustmarl"
    return base / "networks"


def _placeholders(geometry: GeometrySpec) -> dict[str, str]:
    g = geometry
    return {
        "merge_x": f"{g.merge_position_m:.3f}",
        "acc_end_x": f"{g.merge_position_m + g.accel_lane_length_m:.3f}",
        "exit_end_x": f"{g.merge_position_m + g.accel_lane_length_m + g.merge_exit_length_m:.3f}",
        "mainline_x": f"{g.mainline_length_m:.3f}",
        "ramp_in_x": f"{g.merge_position_m - g.ramp_length_m * math.cos(RAMP_ANGLE_RAD):.3f}",
        "ramp_in_y": f"{-g.ramp_length_m * math.sin(RAMP_ANGLE_RAD):.3f}",
        "mainline_speed": f"{g.mainline_speed_mps:.3f}",
        "ramp_speed": f"{g.ramp_speed_mps:.3f}",
        "lane_width": f"{g.lane_width_m:.3f}",
    }


def filled_sources(geometry: GeometrySpec, sources_dir: Path | None = None) -> dict[str, str]:
    """The plain-XML sources with the geometry filled in."""
    sources_dir = sources_dir or network_sources_dir()
    values = _placeholders(geometry)
    filled = {}
    for name in SOURCE_FILES:
        path = sources_dir / name
        if not path.is_file():
            raise SimulationError(f"{path}: network source file not found")
        filled[name] = path.read_text().format(**values)
    return filled


def network_hash(sources: dict[str, str]) -> str:
    digest = hashlib.sha256()
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name].encode() + b"\0")
    digest.update(" ".join(NETCONVERT_OPTIONS).encode())
    digest.update(sumo_version().encode())
    return digest.hexdigest()[:16]


@dataclass(frozen=True)
class LaneGeometry:
    """Where a SUMO lane lies on the corridor axis."""

    lane_id: str
    edge_id: str
    index: int
    corridor_lane: int  # 0 ramp/acceleration lane, 1 right mainline lane, 2 left mainline lane
    x_offset_m: float  # corridor x of the lane's start [m]
    length_m: float


MAINLINE_EDGES = ("up", "merge", "exit", "down")  # in driving order
RAMP_EDGE = "ramp"


def read_lane_geometry(net_path: Path) -> dict[str, LaneGeometry]:
    """Corridor coordinates of every lane, read from the built net.xml.

    Without internal links a vehicle leaves one edge at its end and enters the
    next at position 0, and SUMO measures gaps across edges by lane lengths: so
    corridor x is the cumulative lane length along the mainline, and the ramp
    ends where the acceleration lane starts.
    """
    by_edge: dict[str, list[tuple[str, int, float]]] = {}
    for edge in ET.parse(net_path).getroot().iter("edge"):
        if edge.get("function") == "internal":
            continue
        by_edge[edge.get("id")] = [
            (lane.get("id"), int(lane.get("index")), float(lane.get("length"))) for lane in edge.iter("lane")
        ]
    missing = [e for e in (*MAINLINE_EDGES, RAMP_EDGE) if e not in by_edge]
    if missing:
        raise SimulationError(f"{net_path}: not an on-ramp network (missing edges {', '.join(missing)})")
    lanes: dict[str, LaneGeometry] = {}
    offset = 0.0
    for edge_id in MAINLINE_EDGES:
        for lane_id, index, length in by_edge[edge_id]:
            corridor = index if edge_id == "merge" else index + 1
            lanes[lane_id] = LaneGeometry(lane_id, edge_id, index, corridor, offset, length)
        offset += by_edge[edge_id][0][2]
    merge_start = lanes["merge_0"].x_offset_m
    for lane_id, index, length in by_edge[RAMP_EDGE]:
        lanes[lane_id] = LaneGeometry(lane_id, RAMP_EDGE, index, 0, merge_start - length, length)
    return lanes


def build_network(geometry: GeometrySpec, cache_dir: Path | None = None) -> Path:
    """Return the path of the cached net.xml for this geometry, building it if needed."""
    sources = filled_sources(geometry)
    cache_dir = cache_dir or network_cache_dir()
    target = cache_dir / network_hash(sources)
    net_path = target / "onramp.net.xml"
    if net_path.is_file():
        return net_path
    cache_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".build-", dir=cache_dir))
    try:
        for name, text in sources.items():
            (staging / name).write_text(text)
        command = [
            str(sumo_binary("netconvert")),
            "--node-files", str(staging / "onramp.nod.xml"),
            "--edge-files", str(staging / "onramp.edg.xml"),
            "--connection-files", str(staging / "onramp.con.xml"),
            *NETCONVERT_OPTIONS,
            "--output-file", str(staging / "onramp.net.xml"),
        ]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise SimulationError(f"netconvert failed: {done.stderr.strip().splitlines()[-1:]}")
        try:
            staging.rename(target)  # atomic: concurrent builders race, one wins, all reuse it
        except OSError:
            if not net_path.is_file():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return net_path
