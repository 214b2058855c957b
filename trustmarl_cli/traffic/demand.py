"""The demand of one episode, drawn up front from the job's seed.

Arrivals are Poisson per origin (Section 5.1: 80 % mainline, 20 % ramp); each
vehicle draws a uniform u and is a CAV when u < penetration, and every vehicle
draws human traits whatever its type. With the same seed, therefore, all
methods and penetrations see the same arrival times and the same drivers, and
the CAVs at 30 % are a subset of those at 70 % (common random numbers).

Two optional scenario features (docs/decisions/scenario.md): a demand profile
makes the arrival rate of each origin a function of time (Figure 6; Poisson
arrivals by inversion of the cumulative rate, so no draw is rejected), and a
penetration schedule changes the CAV share of the vehicles departing from a
given time on (Table 4). Without them the plan is exactly the constant-rate one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.spec import DriverPopulationSpec
from trustmarl_cli.spec.models import DemandProfileSpec, PenetrationStep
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


def cumulative_vehicles(times_s: np.ndarray, rates_vph: np.ndarray, at_s: np.ndarray, interpolation: str) -> np.ndarray:
    """Expected arrivals on [0, at_s] of a piecewise rate [veh]: the integral of the rate.

    The rate is linear between the points (`interpolation="linear"`) or held
    from each point to the next (`"step"`); after the last point it holds.
    """
    times_s, rates_vph, at_s = np.asarray(times_s, float), np.asarray(rates_vph, float), np.asarray(at_s, float)
    mass = _segment_mass(times_s, rates_vph, interpolation)
    k = np.clip(np.searchsorted(times_s, at_s, side="right") - 1, 0, times_s.size - 1)
    tau = at_s - times_s[k]
    rate0 = rates_vph[k] / 3600.0
    slope = _slopes(times_s, rates_vph, interpolation)[k]
    return np.concatenate([[0.0], np.cumsum(mass)])[k] + rate0 * tau + 0.5 * slope * tau**2


def _slopes(times_s: np.ndarray, rates_vph: np.ndarray, interpolation: str) -> np.ndarray:
    """d(rate)/dt of each segment, the last (held) one included [veh/s^2]."""
    slopes = np.zeros(times_s.size)
    if interpolation == "linear" and times_s.size > 1:
        slopes[:-1] = np.diff(rates_vph) / 3600.0 / np.diff(times_s)
    return slopes


def _segment_mass(times_s: np.ndarray, rates_vph: np.ndarray, interpolation: str) -> np.ndarray:
    """Expected arrivals [veh] of each bounded segment between consecutive points."""
    length = np.diff(times_s)
    return rates_vph[:-1] / 3600.0 * length + 0.5 * _slopes(times_s, rates_vph, interpolation)[:-1] * length**2


def profile_arrivals(rng: np.random.Generator, times_s: np.ndarray, rates_vph: np.ndarray, end_s: float,
                     interpolation: str) -> np.ndarray:
    """Arrival times [s] on [0, end_s) of a Poisson process with a piecewise rate (inversion).

    Unit-rate Poisson points E_1 < E_2 < ... are mapped through the inverse of
    the cumulative rate Λ(t): t_k = Λ⁻¹(E_k). Inside a segment Λ is quadratic
    (linear rate) or linear (held rate), so each inverse is closed-form.
    """
    times_s, rates_vph = np.asarray(times_s, float), np.asarray(rates_vph, float)
    total = float(cumulative_vehicles(times_s, rates_vph, np.array([end_s]), interpolation)[0])
    if total <= 0.0:
        return np.zeros(0)
    expected = int(total * 1.2 + 50)
    unit = np.cumsum(rng.exponential(1.0, expected))
    while unit[-1] < total:  # rarely needed: extend until the horizon is covered
        unit = np.concatenate([unit, unit[-1] + np.cumsum(rng.exponential(1.0, expected))])
    unit = unit[unit < total]
    start = np.concatenate([[0.0], np.cumsum(_segment_mass(times_s, rates_vph, interpolation))])
    k = np.clip(np.searchsorted(start, unit, side="right") - 1, 0, times_s.size - 1)
    rest = unit - start[k]  # arrivals still to cover inside segment k [veh]
    rate0 = rates_vph[k] / 3600.0
    slope = _slopes(times_s, rates_vph, interpolation)[k]
    # rate0 τ + slope τ²/2 = rest, in the form that is stable for slope -> 0 and for rate0 = 0
    root = np.sqrt(np.maximum(rate0**2 + 2.0 * slope * rest, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(rate0 + root > 0.0, 2.0 * rest / (rate0 + root), 0.0)
    upper = np.append(np.diff(times_s), np.inf)[k]
    return np.minimum(times_s[k] + np.minimum(tau, upper), np.nextafter(end_s, 0.0))


def penetration_at(depart_s: np.ndarray, penetration_pct: float, schedule: tuple[PenetrationStep, ...]) -> np.ndarray:
    """The CAV share [%] that applies to each planned departure: the job's, then each step from its time on."""
    share = np.full(depart_s.size, float(penetration_pct))
    for step in schedule:
        share[depart_s >= step.time_s] = step.penetration_pct
    return share


def origin_arrivals(rng: np.random.Generator, *, density_vph: float, ramp_share: float, end_s: float,
                    profile: DemandProfileSpec | None) -> tuple[np.ndarray, np.ndarray]:
    """Mainline and ramp arrival times [s]: constant rates split by ramp_share, or the profile scaled so its
    peak total is density_vph (ramp_share then plays no part; the profile sets the split)."""
    if profile is None:
        mainline = poisson_arrivals(rng, density_vph * (1.0 - ramp_share), end_s)
        ramp = poisson_arrivals(rng, density_vph * ramp_share, end_s)
        return mainline, ramp
    scale = density_vph / profile.peak_total_vph
    streams = []
    for points in (profile.mainline, profile.ramp):
        times = np.array([p.time_s for p in points])
        rates = np.array([p.veh_per_h for p in points]) * scale
        streams.append(profile_arrivals(rng, times, rates, end_s, profile.interpolation))
    return streams[0], streams[1]


def plan_demand(rng: np.random.Generator, *, density_vph: float, penetration_pct: float, ramp_share: float,
                end_s: float, population: DriverPopulationSpec, profile: DemandProfileSpec | None = None,
                penetration_schedule: tuple[PenetrationStep, ...] = ()) -> DemandPlan:
    mainline, ramp = origin_arrivals(rng, density_vph=density_vph, ramp_share=ramp_share, end_s=end_s,
                                     profile=profile)
    depart = np.concatenate([mainline, ramp])
    is_ramp = np.concatenate([np.zeros(mainline.size, bool), np.ones(ramp.size, bool)])
    order = np.argsort(depart, kind="stable")
    depart, is_ramp = depart[order], is_ramp[order]
    if penetration_schedule:  # the share of each vehicle's departure time as SUMO sees it (0.1 s)
        share_pct = penetration_at(np.round(depart, 1), penetration_pct, penetration_schedule)
        is_cav = rng.random(depart.size) < share_pct / 100.0
    else:
        is_cav = rng.random(depart.size) < penetration_pct / 100.0
    traits = sample_traits(rng, population, is_cav)
    counters = {prefix: 0 for prefix in ID_PREFIX.values()}
    ids = []
    for ramp_vehicle, cav in zip(is_ramp.tolist(), is_cav.tolist()):
        prefix = ID_PREFIX[(ORIGINS[ramp_vehicle], cav)]
        ids.append(f"{prefix}.{counters[prefix]}")
        counters[prefix] += 1
    return DemandPlan(ids, np.round(depart, 1), is_ramp, is_cav, traits)
