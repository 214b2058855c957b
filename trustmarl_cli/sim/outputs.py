"""Read SUMO's output files (tripinfo, collisions, E1 loops, statistics) into columns.

SUMO writes these files itself, which is cheaper than reading the same
quantities through libsumo at every step.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def _records(path: Path, tag: str):
    if not path.is_file() or path.stat().st_size == 0:
        return
    for _, element in ET.iterparse(path, events=("end",)):
        if element.tag == tag:
            yield element
            element.clear()


def _number(text: str | None) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


@dataclass(frozen=True)
class Trips:
    vehicle_id: list[str]
    depart_s: np.ndarray
    arrival_s: np.ndarray  # NaN when unfinished
    duration_s: np.ndarray  # NaN when unfinished


def read_tripinfo(path: Path) -> Trips:
    ids, depart, arrival, duration = [], [], [], []
    for trip in _records(path, "tripinfo"):
        ids.append(trip.get("id"))
        depart.append(_number(trip.get("depart")))
        arrived = _number(trip.get("arrival"))
        finished = arrived >= 0 and trip.get("vaporized", "") in ("", "false")
        arrival.append(arrived if finished else math.nan)
        duration.append(_number(trip.get("duration")) if finished else math.nan)
    return Trips(ids, np.array(depart), np.array(arrival), np.array(duration))


@dataclass(frozen=True)
class Collision:
    time_s: float
    collider: str
    victim: str
    lane: str


def read_collisions(path: Path) -> list[Collision]:
    return [
        Collision(_number(c.get("time")), c.get("collider"), c.get("victim"), c.get("lane", ""))
        for c in _records(path, "collision")
    ]


@dataclass(frozen=True)
class LoopInterval:
    detector_id: str
    begin_s: float
    end_s: float
    vehicles: float  # nVehContrib [veh]
    flow_vph: float
    occupancy_pct: float
    speed_mps: float  # NaN when no vehicle passed


def read_loops(path: Path) -> list[LoopInterval]:
    rows = []
    for interval in _records(path, "interval"):
        speed = _number(interval.get("speed"))
        rows.append(
            LoopInterval(
                interval.get("id"),
                _number(interval.get("begin")),
                _number(interval.get("end")),
                _number(interval.get("nVehContrib")),
                _number(interval.get("flow")),
                _number(interval.get("occupancy")),
                speed if speed >= 0 else math.nan,
            )
        )
    return rows


def read_statistics(path: Path) -> dict[str, int]:
    """Teleports and safety counters of SUMO's --statistic-output."""
    counts = {"teleports": 0, "emergency_brakings": 0, "collisions": 0}
    if not path.is_file():
        return counts
    root = ET.parse(path).getroot()
    teleports = root.find("teleports")
    safety = root.find("safety")
    if teleports is not None:
        counts["teleports"] = int(_number(teleports.get("total")) or 0)
    if safety is not None:
        counts["emergency_brakings"] = int(_number(safety.get("emergencyBraking")) or 0)
        counts["collisions"] = int(_number(safety.get("collisions")) or 0)
    return counts
