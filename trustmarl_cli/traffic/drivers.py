"""Human-driver heterogeneity: traits drawn per driver from the job's seed.

Distributions per style are in ScenarioSpec.drivers (defaults and reasons in
docs/decisions.md, 'Driver heterogeneity'). CAVs get the nominal Table 2 values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.spec import DriverPopulationSpec
from trustmarl_cli.traffic import idm, mobil

STYLES = ("cooperative", "normal", "aggressive")  # style code = index in this tuple
CAV_STYLE = len(STYLES)  # style code of a CAV
STYLE_NAMES = (*STYLES, "cav")

DESIRED_SPEED_RANGE = (20.0, 36.0)  # plausible motorway desired speeds [m/s]
TIME_HEADWAY_RANGE = (0.6, 2.5)  # [s]
MAX_ACCEL_RANGE = (0.5, 2.5)  # [m/s^2]
POLITENESS_RANGE = (0.0, 1.0)  # [-]


@dataclass(frozen=True)
class DriverTraits:
    """One row per driver."""

    style: np.ndarray  # int8 style code, CAV_STYLE for CAVs
    desired_speed: np.ndarray  # v_d [m/s]
    time_headway: np.ndarray  # T [s]
    max_accel: np.ndarray  # a [m/s^2]
    politeness: np.ndarray  # p [-]


def sample_traits(rng: np.random.Generator, population: DriverPopulationSpec, is_cav: np.ndarray) -> DriverTraits:
    """Draw traits for a batch of departing drivers; CAVs get the nominal values.

    Every driver consumes the same number of draws whatever its type, so the
    traits of the n-th human do not depend on how many CAVs came before it.
    """
    n = is_cav.size
    names = list(population.styles)
    shares = np.array([population.styles[s].share for s in names])
    style_idx = rng.choice(len(names), size=n, p=shares / shares.sum())
    style = np.array([STYLES.index(s) for s in names], dtype=np.int8)[style_idx]
    noise = rng.standard_normal((n, 4))
    desired = np.empty(n)
    headway = np.empty(n)
    accel = np.empty(n)
    polite = np.empty(n)
    for k, name in enumerate(names):  # loop over the three styles, not over drivers
        mine = style_idx == k
        spec = population.styles[name]
        for column, (target, params, bounds) in enumerate(
            (
                (desired, spec.desired_speed_mps, DESIRED_SPEED_RANGE),
                (headway, spec.time_headway_s, TIME_HEADWAY_RANGE),
                (accel, spec.max_accel_mps2, MAX_ACCEL_RANGE),
                (polite, spec.politeness, POLITENESS_RANGE),
            )
        ):
            target[mine] = np.clip(params[0] + params[1] * noise[mine, column], *bounds)
    return DriverTraits(
        style=np.where(is_cav, CAV_STYLE, style).astype(np.int8),
        desired_speed=np.where(is_cav, idm.DESIRED_SPEED, desired),
        time_headway=np.where(is_cav, idm.TIME_HEADWAY, headway),
        max_accel=np.where(is_cav, idm.MAX_ACCEL, accel),
        politeness=np.where(is_cav, mobil.POLITENESS, polite),
    )
