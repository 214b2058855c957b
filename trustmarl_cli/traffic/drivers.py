"""Human-driver heterogeneity: traits drawn per driver from the job's seed.

Distributions per style are in ScenarioSpec.drivers (defaults and reasons in
docs/decisions.md, 'Driver heterogeneity'). CAVs get the nominal Table 2 values.
A deceptive driver (docs/decisions/deceptive_drivers.md) also carries the traits
it drives by after its switch (`DriverTraits.switched`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.spec import DriverPopulationSpec
from trustmarl_cli.spec.models import DeceptionSpec
from trustmarl_cli.traffic import idm, mobil

STYLES = ("cooperative", "normal", "aggressive")  # honest human styles; style code = index in this tuple
CAV_STYLE = len(STYLES)  # style code of a CAV
# The deceptive style comes after the CAV code, so that the codes of every existing style (and the trust
# table's groups, metrics/trust_totals.py) keep their values.
DECEPTIVE_STYLE = CAV_STYLE + 1
STYLE_NAMES = (*STYLES, "cav", "deceptive")  # name of each style code
STYLE_CODE = {name: code for code, name in enumerate(STYLE_NAMES)}

DESIRED_SPEED_RANGE = (20.0, 36.0)  # plausible motorway desired speeds [m/s]
TIME_HEADWAY_RANGE = (0.6, 2.5)  # [s]
MAX_ACCEL_RANGE = (0.5, 2.5)  # [m/s^2]
POLITENESS_RANGE = (0.0, 1.0)  # [-]


@dataclass(frozen=True)
class SwitchedTraits:
    """The traits a deceptive driver drives by after its switch (one row per driver; NaN where not deceptive)."""

    desired_speed: np.ndarray  # v_d [m/s]
    time_headway: np.ndarray  # T [s]
    max_accel: np.ndarray  # a [m/s^2]
    politeness: np.ndarray  # p [-]


@dataclass(frozen=True)
class DriverTraits:
    """One row per driver."""

    style: np.ndarray  # int8 style code (STYLE_NAMES), CAV_STYLE for CAVs
    desired_speed: np.ndarray  # v_d [m/s]
    time_headway: np.ndarray  # T [s]
    max_accel: np.ndarray  # a [m/s^2]
    politeness: np.ndarray  # p [-]
    switched: SwitchedTraits | None = None  # deceptive drivers' traits after the switch; None without the style


TRAIT_COLUMNS = (("desired_speed_mps", DESIRED_SPEED_RANGE), ("time_headway_s", TIME_HEADWAY_RANGE),
                 ("max_accel_mps2", MAX_ACCEL_RANGE), ("politeness", POLITENESS_RANGE))
"""The drawn traits in the order of the standard normals' columns: the spec field of each (mean, sd) and its range."""


def _trait(params: tuple[float, float], noise: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """A normal (mean, sd) trait from standard normal draws, clipped to its plausible range."""
    return np.clip(params[0] + params[1] * noise, *bounds)


def traits_from_noise(spec, noise: np.ndarray) -> tuple[np.ndarray, ...]:
    """Desired speed [m/s], time headway [s], maximum acceleration [m/s^2] and politeness [-] from the standard
    normals `noise` [n, 4], by the (mean, sd) pairs of `spec` (a style or a deception: `TRAIT_COLUMNS`' fields)."""
    return tuple(_trait(getattr(spec, field), noise[:, column], bounds)
                 for column, (field, bounds) in enumerate(TRAIT_COLUMNS))


def switched_traits(noise: np.ndarray, deception: DeceptionSpec, honest_desired_speed: np.ndarray) -> SwitchedTraits:
    """The after-switch traits of deceptive drivers from the standard normals `noise` [n, 4] that drew their honest
    ones: each driver keeps its rank in every trait (no extra draw, so the other drivers' traits do not depend on
    whether the population has deceptive drivers). The desired speed never falls at the switch: SUMO would apply
    a lower maxSpeed as a hard speed cut, up to the emergency deceleration [m/s]."""
    desired, headway, accel, polite = traits_from_noise(deception, noise)
    return SwitchedTraits(desired_speed=np.maximum(desired, honest_desired_speed), time_headway=headway,
                          max_accel=accel, politeness=polite)


def sample_traits(rng: np.random.Generator, population: DriverPopulationSpec, is_cav: np.ndarray) -> DriverTraits:
    """Draw traits for a batch of departing drivers; CAVs get the nominal values.

    Every driver consumes the same number of draws whatever its type, so the
    traits of the n-th human do not depend on how many CAVs came before it.
    Styles are drawn in style-code order (STYLE_NAMES), never in the order of the
    spec's mapping: a spec read back from its `_jobs/` JSON, whose keys are sorted,
    draws the same drivers as the matrix it came from.
    """
    n = is_cav.size
    names = sorted(population.styles, key=STYLE_CODE.__getitem__)
    shares = np.array([population.styles[s].share for s in names])
    style_idx = rng.choice(len(names), size=n, p=shares / shares.sum())
    style = np.array([STYLE_CODE[s] for s in names], dtype=np.int8)[style_idx]
    noise = rng.standard_normal((n, 4))
    desired, headway, accel, polite = (np.empty(n) for _ in TRAIT_COLUMNS)
    for k, name in enumerate(names):  # loop over the styles, not over drivers
        mine = style_idx == k
        for target, values in zip((desired, headway, accel, polite),
                                  traits_from_noise(population.styles[name], noise[mine]), strict=True):
            target[mine] = values
    switched = None
    deceptive = population.styles.get("deceptive")
    if deceptive is not None:
        mine = (style == DECEPTIVE_STYLE) & ~is_cav
        after = switched_traits(noise, deceptive.deception, desired)
        switched = SwitchedTraits(*(np.where(mine, getattr(after, name), np.nan)
                                    for name in ("desired_speed", "time_headway", "max_accel", "politeness")))
    return DriverTraits(
        style=np.where(is_cav, CAV_STYLE, style).astype(np.int8),
        desired_speed=np.where(is_cav, idm.DESIRED_SPEED, desired),
        time_headway=np.where(is_cav, idm.TIME_HEADWAY, headway),
        max_accel=np.where(is_cav, idm.MAX_ACCEL, accel),
        politeness=np.where(is_cav, mobil.POLITENESS, polite),
        switched=switched,
    )
