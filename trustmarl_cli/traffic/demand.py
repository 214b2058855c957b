"""The demand of one episode, drawn up front from the job's seed.

Arrivals are Poisson per origin (Section 5.1: 80 % mainline, 20 % ramp); each
vehicle draws a uniform u and is a CAV when u < penetration, and every vehicle
draws human traits whatever its type. With the same seed, therefore, all
methods and penetrations see the same arrival times and the same drivers, and
the CAVs at 30 % are a subset of those at 70 % (common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.spec import DriverPopulationSpec
from trustmarl_cli.traffic.drivers import DriverTraits, sample_traits

ORIGINS = ("mainline", "ramp")
ID_PREFIX = {("mainline", False): "main_hv", ("mainline", True): "main_cav",
             ("ramp", False): "ramp_hv", ("ramp", True): "ramp_cav"}


@dataclass(frozen=True)
class DemandPlan:
    """Every vehicle of the episode, in departure order."""

    vehicle_id: list[str]
    depart_s: np.ndarray
    is_ramp: np.ndarray
    is_cav: np.ndarray
    traits: DriverTraits  # CAVs carry the nominal Table 2 values

    @property
    def size(self) -> int:
        return len(self.vehicle_id)


def poisson_arrivals(rng: np.random.Generator, rate_vph: float, end_s: float) -> np.ndarray:
    """Arrival times [s] of a Poisson process with rate_vph on [0, end_s)."""
    if rate_vph <= 0:
        return np.zeros(0)
    mean_headway = 3600.0 / rate_vph
    expected = int(end_s / mean_headway * 1.2 + 50)
    times = np.cumsum(rng.exponential(mean_headway, expected))
    while times[-1] < end_s:  # rarely needed: extend until the horizon is covered
        times = np.concatenate([times, times[-1] + np.cumsum(rng.exponential(mean_headway, expected))])
    return times[times < end_s]


def plan_demand(rng: np.random.Generator, *, density_vph: float, penetration_pct: float, ramp_share: float,
                end_s: float, population: DriverPopulationSpec) -> DemandPlan:
    mainline = poisson_arrivals(rng, density_vph * (1.0 - ramp_share), end_s)
    ramp = poisson_arrivals(rng, density_vph * ramp_share, end_s)
    depart = np.concatenate([mainline, ramp])
    is_ramp = np.concatenate([np.zeros(mainline.size, bool), np.ones(ramp.size, bool)])
    order = np.argsort(depart, kind="stable")
    depart, is_ramp = depart[order], is_ramp[order]
    is_cav = rng.random(depart.size) < penetration_pct / 100.0
    traits = sample_traits(rng, population, is_cav)
    counters = {prefix: 0 for prefix in ID_PREFIX.values()}
    ids = []
    for ramp_vehicle, cav in zip(is_ramp.tolist(), is_cav.tolist()):
        prefix = ID_PREFIX[(ORIGINS[ramp_vehicle], cav)]
        ids.append(f"{prefix}.{counters[prefix]}")
        counters[prefix] += 1
    return DemandPlan(ids, np.round(depart, 1), is_ramp, is_cav, traits)
