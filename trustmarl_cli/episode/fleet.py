"""Who is in the network: the planned vehicles (one slot each) and the active set."""

from __future__ import annotations

import numpy as np

from trustmarl_cli.metrics.tables import Roster
from trustmarl_cli.spec import DriverPopulationSpec
from trustmarl_cli.traffic.demand import DemandPlan
from trustmarl_cli.traffic.drivers import CAV_STYLE, STYLES
from trustmarl_cli.traffic.human_driver import DriverParams

CAV_YIELD_STYLE = "normal"  # CAVs under the human model yield like a normal driver


def _style_table(population: DriverPopulationSpec, column: str, default) -> np.ndarray:
    """Per style code (STYLES order, then CAV) the value of one yielding attribute."""
    values = []
    for name in (*STYLES, CAV_YIELD_STYLE):
        spec = population.styles.get(name)
        value = getattr(spec, column) if spec is not None else None
        values.append(default if value is None else value)
    return np.array(values)


class Fleet:
    """Slot k is the k-th vehicle of the demand plan; the active set changes every step."""

    def __init__(self, plan: DemandPlan, population: DriverPopulationSpec):
        self.plan = plan
        self.slot_of = {veh_id: k for k, veh_id in enumerate(plan.vehicle_id)}
        self.has_merged = np.zeros(plan.size, dtype=bool)
        self.depart_s = np.full(plan.size, np.nan)  # actual insertion time
        traits = plan.traits
        yield_style = np.where(traits.style == CAV_STYLE, len(STYLES), traits.style)
        # Each slot's driver parameters, one row per DriverParams field: a decision step takes its vehicles'
        # columns in one indexing (`driver_params`) instead of one per field.
        self._params_by_slot = np.stack([
            traits.desired_speed, traits.time_headway, traits.max_accel, traits.politeness,
            _style_table(population, "yield_from_m", np.nan).astype(float)[yield_style],
        ]).astype(float, copy=False)
        self._closes_by_slot = _style_table(population, "closes_gaps", False).astype(bool)[yield_style]
        self.active_ids: list[str] = []
        self.active_slots = np.zeros(0, dtype=np.int64)

    @property
    def size(self) -> int:
        return self.plan.size

    def slots_of(self, ids: tuple[str, ...]) -> np.ndarray:
        return np.fromiter(map(self.slot_of.__getitem__, ids), dtype=np.int64, count=len(ids))

    def add(self, ids: tuple[str, ...], time_s: float) -> None:
        slots = self.slots_of(ids)
        self.depart_s[slots] = time_s
        self.active_ids = self.active_ids + list(ids)
        self.active_slots = np.concatenate([self.active_slots, slots])

    def remove(self, ids: tuple[str, ...]) -> None:
        gone = set(ids)
        keep = [k for k, v in enumerate(self.active_ids) if v not in gone]
        self.active_ids = [self.active_ids[k] for k in keep]
        self.active_slots = self.active_slots[np.array(keep, dtype=np.int64)]

    def driver_params(self, slots: np.ndarray) -> DriverParams:
        """The drivers of `slots`: their traits, and their style's yielding (CAVs yield as CAV_YIELD_STYLE)."""
        columns = self._params_by_slot[:, slots]
        return DriverParams(
            desired_speed=columns[0], time_headway=columns[1], max_accel=columns[2], politeness=columns[3],
            yield_from_m=columns[4], closes_gaps=self._closes_by_slot[slots],
        )

    def roster(self) -> Roster:
        return Roster(self.plan.vehicle_id, self.plan.is_cav, self.plan.is_ramp, self.plan.traits.style,
                      self.depart_s, self.plan.traits.desired_speed)
