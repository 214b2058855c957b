"""Pydantic models for scenarios, experiment matrices and jobs.

Defaults are the paper's values (Section 5.1, Table 2) wherever the paper gives
one; every other default is recorded in docs/decisions.md.
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any, Literal, get_args

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from trustmarl_cli.spec.variants import (
    ScenarioPoint,
    ScenarioVariant,
    SweepPath,
    VariantLabel,
    check_variant_names,
    deep_merged,
    scenario_points,
    validated_override,
    variants_from_input,
)

Percent = Annotated[float, Field(ge=0.0, le=100.0)]
VehiclesPerHour = Annotated[float, Field(gt=0.0, le=10_000.0)]
Seed = Annotated[int, Field(ge=0, le=2**31 - 1)]
MethodName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[a-z0-9][a-z0-9_-]*$")]
PolicyArithmetic = Literal["blas", "fixed-order"]  # how a learned policy's products run (ScenarioSpec)
POLICY_ARITHMETIC = get_args(PolicyArithmetic)


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class GeometrySpec(_Frozen):
    """Road layout of the on-ramp merge (Section 5.1, Figure 3)."""

    mainline_length_m: float = Field(10_000.0, gt=0, le=50_000, description="mainline length [m]")
    merge_position_m: float = Field(5_000.0, gt=0, description="start of the acceleration lane along the mainline [m]")
    accel_lane_length_m: float = Field(250.0, gt=20, le=2_000, description="acceleration-lane length [m]")
    ramp_length_m: float = Field(500.0, gt=20, le=5_000, description="on-ramp length before the acceleration lane [m]")
    merge_exit_length_m: float = Field(200.0, gt=10, le=2_000, description="merge-zone stretch after the acceleration lane [m]")
    lane_width_m: float = Field(3.75, gt=2.0, le=5.0, description="lane width [m]")
    mainline_speed_mps: float = Field(33.3, gt=0, le=60, description="mainline speed limit [m/s]")
    ramp_speed_mps: float = Field(22.2, gt=0, le=60, description="ramp advisory speed [m/s]")
    detector_spacing_m: float = Field(250.0, gt=10, le=5_000, description="E1 loop spacing on every lane [m]")

    @model_validator(mode="after")
    def _merge_fits_on_mainline(self) -> GeometrySpec:
        downstream = self.mainline_length_m - self.merge_position_m - self.accel_lane_length_m
        if downstream <= self.merge_exit_length_m + 10.0:
            raise ValueError(
                "merge_position_m + accel_lane_length_m + merge_exit_length_m must lie inside mainline_length_m"
            )
        if self.merge_position_m < 50.0:
            raise ValueError("merge_position_m must leave at least 50 m of mainline upstream of the merge")
        return self


class DeceptionSpec(_Frozen):
    """When a deceptive driver stops driving by its honest traits, and the traits it drives by from then on
    (issue 29; docs/decisions/deceptive_drivers.md). The defaults after the switch are the default aggressive
    style's. Each driver keeps its rank in every trait: its trait after the switch is drawn from the same
    standard normal as before (no extra draw), and its desired speed never falls at the switch (a lower SUMO
    maxSpeed would be a hard speed cut)."""

    switch: Literal["position", "time", "encounters"] = Field(
        "position",
        description="position: once the front bumper passes switch_position_m; time: switch_after_s after its "
        "departure; encounters: after switch_after_encounters decision steps with a merge encounter",
    )
    switch_position_m: float = Field(
        0.0, ge=-20_000.0, le=5_000.0,
        description="corridor position of the switch relative to the start of the acceleration lane: 0 there "
        "(mergers beside it are committed: the lane is a dead end), -300 the start of the control zone [m]",
    )
    switch_after_s: float = Field(60.0, ge=0.0, le=86_400.0, description="time since departure [s]")
    switch_after_encounters: int = Field(
        3, ge=0, le=10_000,
        description="decision steps with a merger beside or just ahead (the unit of vehicles.n_merge_encounters): "
        "it yields for that many steps, then closes the gap [-]",
    )
    desired_speed_mps: tuple[float, float] = Field((31.5, 1.5), description="after: normal (mean, sd) of v_d [m/s]")
    time_headway_s: tuple[float, float] = Field((0.9, 0.1), description="after: normal (mean, sd) of IDM T [s]")
    max_accel_mps2: tuple[float, float] = Field((1.4, 0.15), description="after: normal (mean, sd) of IDM a [m/s^2]")
    politeness: tuple[float, float] = Field((0.0, 0.02), description="after: normal (mean, sd) of MOBIL p [-]")
    yield_from_m: float | None = Field(
        None, description="after: yields to a merger at most this far behind it [m]; None never yields")
    closes_gaps: bool = Field(True, description="after: closes the gap in front of a merging vehicle")


class DriverStyleSpec(_Frozen):
    """Trait distribution of one human driving style (docs/decisions.md, 'Driver heterogeneity')."""

    share: float = Field(ge=0.0, le=1.0, description="fraction of human drivers with this style")
    desired_speed_mps: tuple[float, float] = Field(description="normal (mean, sd) of desired speed v_d [m/s]")
    time_headway_s: tuple[float, float] = Field(description="normal (mean, sd) of IDM time headway T [s]")
    max_accel_mps2: tuple[float, float] = Field(description="normal (mean, sd) of IDM maximum acceleration a [m/s^2]")
    politeness: tuple[float, float] = Field(description="normal (mean, sd) of MOBIL politeness p [-]")
    yield_from_m: float | None = Field(
        description="yields to a merging vehicle at most this far behind it [m]; None never yields"
    )
    closes_gaps: bool = Field(description="accelerates to close the gap in front of a merging vehicle")
    deception: DeceptionSpec | None = Field(
        None, exclude_if=lambda value: value is None,
        description="the `deceptive` style only: when it switches and what it drives like after; the fields above "
        "are its honest traits (before the switch). Left out of the dump while None, so the other styles keep "
        "their job ids (docs/decisions/deceptive_drivers.md)",
    )


def _default_styles() -> dict[str, DriverStyleSpec]:
    return {
        "cooperative": DriverStyleSpec(
            share=0.3,
            desired_speed_mps=(28.5, 1.5),
            time_headway_s=(1.5, 0.1),
            max_accel_mps2=(0.9, 0.1),
            politeness=(0.5, 0.1),
            yield_from_m=10.0,
            closes_gaps=False,
        ),
        "normal": DriverStyleSpec(
            share=0.5,
            desired_speed_mps=(30.0, 1.5),
            time_headway_s=(1.2, 0.1),
            max_accel_mps2=(1.0, 0.1),
            politeness=(0.2, 0.05),
            yield_from_m=-10.0,
            closes_gaps=False,
        ),
        "aggressive": DriverStyleSpec(
            share=0.2,
            desired_speed_mps=(31.5, 1.5),
            time_headway_s=(0.9, 0.1),
            max_accel_mps2=(1.4, 0.15),
            politeness=(0.0, 0.02),
            yield_from_m=None,
            closes_gaps=True,
        ),
    }


class DriverPopulationSpec(_Frozen):
    """Human-driver heterogeneity; every draw comes from the job's seed.

    `deceptive` is never in the default mix (the default dump, hence every existing job id, stays as it was);
    a matrix adds it with a share of its own (docs/decisions/deceptive_drivers.md).
    """

    styles: dict[Literal["cooperative", "normal", "aggressive", "deceptive"], DriverStyleSpec] = Field(
        default_factory=_default_styles
    )
    accel_noise_mps2: float = Field(
        0.0, ge=0.0, le=1.0, exclude_if=lambda value: value == 0.0,
        description="a stochastic human model: the standard deviation of an acceleration noise added to every human "
        "driver's car following, drawn per driver and human-model step from the job's seed and held over the step "
        "(traffic/noise.py, docs/decisions/stochastic_humans.md); 0, the default, is the deterministic IDM and is "
        "left out of the dump, so every existing job keeps its id [m/s^2]",
    )

    @model_validator(mode="before")
    @classmethod
    def _deceptive_style_switches(cls, data):
        """A `deceptive` style given without `deception` gets the default switch, written into the spec (and so
        into the job id) rather than implied."""
        if not isinstance(data, dict) or not isinstance(data.get("styles"), dict):
            return data
        deceptive = data["styles"].get("deceptive")
        if isinstance(deceptive, dict) and deceptive.get("deception") is None:
            return {**data, "styles": {**data["styles"], "deceptive": {**deceptive, "deception": {}}}}
        if isinstance(deceptive, DriverStyleSpec) and deceptive.deception is None:
            switched = deceptive.model_copy(update={"deception": DeceptionSpec()})
            return {**data, "styles": {**data["styles"], "deceptive": switched}}
        return data

    @model_validator(mode="after")
    def _shares_sum_to_one(self) -> DriverPopulationSpec:
        total = sum(s.share for s in self.styles.values())
        if abs(total - 1.0) > 1e-6:
            raise ValueError(f"style shares must sum to 1, got {total:g}")
        honest = [name for name, s in self.styles.items() if name != "deceptive" and s.deception is not None]
        if honest:
            raise ValueError(f"only the deceptive style switches: remove styles.{honest[0]}.deception")
        return self


class TrustEvidenceSpec(_Frozen):
    """When a neighbour's behaviour is evidence for δ (Eq 18), judged against a nominal Table 2 driver.

    docs/decisions/trust_integration.md argues every value; none is tuned on a metric.
    """

    yield_margin_mps2: float = Field(
        0.3, ge=0.0, le=3.0,
        description="target-lane follower: slowing this far below nominal IDM towards its own leader is yielding [m/s^2]",
    )
    courteous_time_gap_s: float = Field(
        1.2, gt=0.0, le=5.0,
        description="target-lane follower: a time gap at least this long that does not shrink makes room (IDM T, Table 2) [s]",
    )
    gap_tolerance_m: float = Field(
        0.5, ge=0.0, le=10.0, description="a gap that shrinks by at most this over a judging period 'does not shrink' [m]"
    )
    planned_followers: Literal["by-plan", "by-gap"] = Field(
        "by-plan",
        description="target-lane follower that a lane-change game asked to keep its speed or open a gap (a CAV): "
        "by-plan: δ = 1 when it kept the plan (0.4.4); by-gap: judged as any follower, by yielding or a courteous "
        "gap that does not shrink (0.4.3; a follower that kept a 'keep' plan and drove past a slow merger was "
        "δ = 0). docs/decisions/trust_integration.md, 'Followers with a game plan'",
    )
    plan_margin_mps2: float = Field(
        0.1, ge=0.0, le=3.0,
        description="by-plan: a realised acceleration at most this above the planned one keeps the plan "
        "(shield_share's tolerance) [m/s^2]",
    )
    relevant_time_gap_s: float = Field(
        3.0, gt=0.0, le=20.0,
        description="a follower farther back than this time gap is not interacting: no evidence [s]",
    )
    cut_in_min_time_gap_s: float = Field(
        1.0, gt=0.0, le=5.0, description="cut-in: courteous only when it leaves the CAV at least this time gap [s]"
    )
    cut_in_min_ttc_s: float = Field(
        3.0, gt=0.0, le=20.0, description="cut-in: courteous only when it leaves the CAV at least this TTC [s]"
    )
    close_follow_headway_s: float = Field(
        1.0, gt=0.0, le=5.0, description="follower of a CAV: a time headway below this is tailgating (δ = 0) [s]"
    )
    nominal_brake_margin_mps2: float = Field(
        0.3, ge=0.0, le=3.0,
        description="follower of a CAV: a gap at which nominal IDM would brake harder than this is too close "
                    "(Table 2 MOBIL Δa_th) [m/s^2]",
    )
    hard_brake_mps2: float = Field(
        1.0, gt=0.0, le=10.0,
        description="leader: braking harder than this over a judging period, without a reason, is δ = 0 (below SUMO's b) [m/s^2]",
    )
    reason_brake_mps2: float = Field(
        0.5, ge=0.0, le=10.0,
        description="leader: its own nominal IDM (or its own leader) asking for this much braking is a reason [m/s^2]",
    )
    min_judge_speed_mps: float = Field(
        5.0, ge=0.0, le=40.0, description="headways of followers slower than this (queues) are no evidence [m/s]"
    )
    target_follower_period_s: float = Field(
        1.0, ge=0.0, le=60.0, description="at most one target-lane follower update per pair in this period [s]"
    )
    close_follower_period_s: float = Field(
        5.0, ge=0.0, le=600.0, description="at most one close-follower update per pair in this period [s]"
    )
    cav_followers: Literal["by-own-law", "by-idm"] = Field(
        "by-own-law",
        description="close follower that is a CAV under the learned methods' `safe` bound: by-own-law: too close "
        "only where that bound would brake harder than nominal_brake_margin_mps2 (0.6.0); by-idm: against the "
        "nominal IDM driver and close_follow_headway_s like any follower (0.5.0, which read the bound's "
        "1.0 s + s0 following as tailgating). docs/decisions/trust_integration.md, 'CAV followers'",
    )
    human_close_followers: Literal["by-idm", "headway-at-free-road", "tailgating-only"] = Field(
        "by-idm", exclude_if=lambda value: value == "by-idm",
        description="close follower that is a human driver (or any follower when the CAVs drive by IDM): by-idm: "
        "too close against nominal IDM or close_follow_headway_s is δ = 0, a settled longer gap δ = 1 (0.6.0); "
        "headway-at-free-road: at or above `trust.evidence.free_road_speed_mps` only a headway below "
        "close_follow_headway_s is evidence (δ = 0); tailgating-only: too close is δ = 0 and a longer gap is no "
        "evidence, as a leader driving on is none. Left out of the dump at by-idm, so every job keeps its id. "
        "docs/decisions/trust_integration.md, 'Human close followers'",
    )
    leader_brake_period_s: float = Field(
        5.0, ge=0.0, le=600.0, description="at most one leader-braking update per pair in this period [s]"
    )

    @model_validator(mode="after")
    def _headways_ordered(self) -> TrustEvidenceSpec:
        if self.reason_brake_mps2 > self.hard_brake_mps2:
            raise ValueError("reason_brake_mps2 must not exceed hard_brake_mps2")
        return self


class AsymmetricTrustSpec(_Frozen):
    """Rates of the asymmetric trust update (`trust.update.update_trust_asymmetric`): Eq 17 with one rate towards
    a cooperation and another towards a defection. docs/decisions/robust_trust.md, 'The rates' argues both from
    Table 2's α̂ and τ; none is tuned on a metric."""

    alpha_up: float = Field(
        0.3, gt=0.0, lt=1.0,
        description="α_up, the rate where δ lies above T (a cooperation): Table 2's α̂ halved, so that after a "
                    "defection two cooperations in a row, not one, bring a driver back to τ [-]")
    alpha_down: float = Field(
        0.9, gt=0.0, lt=1.0,
        description="α_down, the rate where δ lies below T (a defection): above 1 - τ, so that one defection takes "
                    "any driver, however trusted, below τ [-]")


class TrustSpec(_Frozen):
    """Trust model of Section 4.2 (Eqs 17-18, Table 2) and when behaviour counts as evidence."""

    initial_trust: float = Field(0.5, ge=0.0, le=1.0, description="T_ij(0) (Table 2) [-]")
    alpha_hat: float = Field(0.6, gt=0.0, lt=1.0, description="α̂, smoothing factor of Eq 17 (Table 2) [-]")
    tau: float = Field(0.4, ge=0.0, lt=1.0, description="τ, trust threshold of Eqs 13 and 19 (Table 2) [-]")
    uniform_cooperation_factor: float = Field(
        0.18, ge=0.0, le=1.0,
        description="λ of Eq 7 for marl and marl-gt (uniform Eq 12 weights): the mean λ of Eq 13 that trust-marl "
                    "measures in training (bench/probes/cooperation_factor.py) [-]")
    evidence: TrustEvidenceSpec = Field(default_factory=TrustEvidenceSpec)
    # Left out of the dump at their defaults (`_omit_the_default_update`), as is `sharing`.
    update: Literal["ewma", "asymmetric"] = Field(
        "ewma",
        description="the trust update: ewma, Eq 17 with alpha_hat (the paper's); asymmetric, Eq 17 with the rates "
                    "of `asymmetric`, falling faster on a defection than it rises on a cooperation "
                    "(docs/decisions/robust_trust.md)")
    asymmetric: AsymmetricTrustSpec | None = Field(
        None,
        description="rates of the asymmetric update; only with update: asymmetric, which fills in the defaults "
                    "when it is left out")
    sharing: Literal["pairwise", "fleet"] = Field(
        "pairwise",
        description="whose observations a CAV's trust pools: pairwise, its own (T_ij per pair, the paper's reading); "
                    "fleet, every CAV's, shared over V2V (one T_j per trusted vehicle, the same judgements pooled; "
                    "docs/decisions/trust_sharing.md)")

    @model_serializer(mode="wrap")
    def _omit_the_default_update(self, handler):
        """Leave `update: ewma` and the unset rates out of the dump, so that every spec written before them keeps
        its job id and scenario hash (docs/decisions/robust_trust.md, 'Job ids'), as ScenarioSpec leaves out its
        unused features."""
        data = handler(self)
        if isinstance(data, dict):
            if self.update == "ewma":
                data.pop("update", None)
            if self.asymmetric is None:
                data.pop("asymmetric", None)
            if self.sharing == "pairwise":
                data.pop("sharing", None)
        return data

    @model_validator(mode="before")
    @classmethod
    def _asymmetric_rates_default(cls, data):
        """update: asymmetric without its rates takes the defaults, written out so that they enter the job id."""
        if isinstance(data, dict) and data.get("update") == "asymmetric" and data.get("asymmetric") is None:
            return {**data, "asymmetric": {}}
        return data

    @model_validator(mode="after")
    def _rates_only_for_asymmetric(self) -> TrustSpec:
        if self.update != "asymmetric" and self.asymmetric is not None:
            raise ValidationError.from_exception_data("asymmetric", [InitErrorDetails(
                # an override that turns a base scenario's asymmetric update back to ewma clears its rates too
                type=PydanticCustomError("unused_rates", "set only with update: asymmetric (update is {update}; "
                                         "leave it out, or write asymmetric: null in an override)",
                                         {"update": self.update}),
                loc=("asymmetric",), input=self.asymmetric.model_dump())])
        return self


class SafeBoundSpec(_Frozen):
    """The collision-avoidance bound of the learned methods' CAVs (traffic/safe_following.py; issue 28,
    docs/decisions/learning.md 'The safety bound'). Sources, none from the evaluation metrics."""

    reaction_time_s: float = Field(
        1.0, gt=0.0, le=3.0, description="ρ: how long the follower holds its command before it brakes; SUMO's "
        "default vType tau (1.0 s), the Krauss reaction time of the learned CAVs' vType [s]",
    )
    max_decel_mps2: float = Field(
        4.0, gt=0.0, le=9.0, description="b: how hard leader and follower brake in the worst case; Table 2's "
        "b_safe (the learners' lower action bound) [m/s^2]",
    )
    min_gap_m: float = Field(2.0, ge=0.0, le=20.0, description="s0 left when both have stopped; Table 2's IDM s0 [m]")


class TimespaceSpec(_Frozen):
    """Speeds for the report's time-space diagram of the merge zone (docs/decisions/report.md).

    Off by default: it adds a fifth table (`timespace`), about (duration / resolution) x
    (zone + 2 margins) / bin x 3 lanes rows at most. Samples are every vehicle's speed at each
    decision step (`decision_interval_s`), so `resolution_s` is a whole multiple of it.
    """

    enabled: bool = Field(False, description="record the timespace table")
    resolution_s: float = Field(1.0, gt=0.0, le=3_600.0, description="time bin [s]")
    bin_m: float = Field(25.0, gt=0.0, le=1_000.0, description="corridor x bin [m]")
    margin_m: float = Field(
        200.0, ge=0.0, le=5_000.0, description="extent beyond the merge zone (metrics/zone.py) on both sides [m]"
    )


def _pair_to_fields(data, names: tuple[str, str]):
    """Accept a point written as a two-element list `[time_s, value]` as well as a mapping."""
    if isinstance(data, (list, tuple)) and len(data) == 2:
        return dict(zip(names, data))
    return data


def _check_times_increasing(points: tuple, *, first_at_zero: bool) -> None:
    """Raise a ValidationError located at `[k].time_s` of the first point out of order."""
    problems = []
    if first_at_zero and points and points[0].time_s != 0.0:
        problems.append(InitErrorDetails(
            type=PydanticCustomError("profile_start", "the first point must be at time_s 0"),
            loc=(0, "time_s"), input=points[0].time_s))
    for k in range(1, len(points)):
        if points[k].time_s <= points[k - 1].time_s:
            problems.append(InitErrorDetails(
                type=PydanticCustomError(
                    "not_increasing", f"must be greater than the previous time_s ({points[k - 1].time_s:g})"),
                loc=(k, "time_s"), input=points[k].time_s))
            break
    if problems:
        raise ValidationError.from_exception_data("points", problems)


class RatePoint(_Frozen):
    """One point of a demand profile: the arrival rate of one origin at one time (Figure 6)."""

    time_s: float = Field(ge=0.0, le=172_800, description="simulation time, from the start of the warm-up [s]")
    veh_per_h: float = Field(ge=0.0, le=10_000.0, description="arrival rate at this time [veh/h]")

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, data):
        return _pair_to_fields(data, ("time_s", "veh_per_h"))


class DemandProfileSpec(_Frozen):
    """Time-varying demand per origin (Section 6.3, Figure 6); docs/decisions/scenario.md.

    The profile gives the shape of the demand; the job's density is its peak
    total: every rate is scaled by density / `peak_total_vph` (1 when the matrix
    lists the profile's own peak). Before the first point there is nothing (it
    is at 0 s); after the last point its rate holds.
    """

    mainline: tuple[RatePoint, ...] = Field(min_length=1, description="(time_s, veh_per_h) points of the mainline")
    ramp: tuple[RatePoint, ...] = Field(min_length=1, description="(time_s, veh_per_h) points of the ramp")
    interpolation: Literal["linear", "step"] = Field(
        "linear", description="linear between points (Figure 6), or each rate held until the next point"
    )

    @field_validator("mainline", "ramp")
    @classmethod
    def _times_start_at_zero_and_increase(cls, points: tuple[RatePoint, ...]) -> tuple[RatePoint, ...]:
        _check_times_increasing(points, first_at_zero=True)
        return points

    @model_validator(mode="after")
    def _some_demand(self) -> DemandProfileSpec:
        if self.peak_total_vph <= 0.0:
            raise ValueError("every rate is 0: the profile has no demand")
        return self

    @property
    def peak_total_vph(self) -> float:
        """Largest mainline + ramp rate [veh/h]; it lies on a point of either origin (linear or step)."""
        times = sorted({p.time_s for p in (*self.mainline, *self.ramp)})
        return max(self.rate_vph("mainline", t) + self.rate_vph("ramp", t) for t in times)

    def rate_vph(self, origin: Literal["mainline", "ramp"], time_s):
        """The unscaled rate of one origin at `time_s` (a number or an array) [veh/h]."""
        points = getattr(self, origin)
        times = np.array([p.time_s for p in points])
        rates = np.array([p.veh_per_h for p in points])
        if self.interpolation == "linear":
            values = np.interp(time_s, times, rates)
        else:
            values = rates[np.searchsorted(times, time_s, side="right") - 1]
        return float(values) if np.ndim(values) == 0 else values

    def mean_total_vph(self, until_s: float) -> float:
        """Unscaled mainline + ramp rate averaged over [0, until_s] (for cost estimates; 1 s resolution) [veh/h]."""
        at = np.linspace(0.0, until_s, max(2, int(until_s) + 1))
        return float(np.mean(self.rate_vph("mainline", at) + self.rate_vph("ramp", at)))


class PenetrationStep(_Frozen):
    """From `time_s` on, vehicles depart as CAVs with this share (Table 4: 70 % -> 30 %)."""

    time_s: float = Field(gt=0.0, le=172_800, description="planned departure time from which the share applies [s]")
    penetration_pct: Percent = Field(description="CAV share of the vehicles departing from time_s on [%]")

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, data):
        return _pair_to_fields(data, ("time_s", "penetration_pct"))


class ScenarioSpec(_Frozen):
    """One SUMO scenario: geometry, demand split, timing and metric thresholds."""

    geometry: GeometrySpec = Field(default_factory=GeometrySpec)
    drivers: DriverPopulationSpec = Field(default_factory=DriverPopulationSpec)
    ramp_share: float = Field(0.2, gt=0.0, lt=1.0, description="share of demand entering from the ramp [-]")
    warmup_s: float = Field(3_600.0, ge=0.0, le=86_400, description="warm-up excluded from metrics [s]")
    duration_s: float = Field(18_000.0, gt=0.0, le=172_800, description="data-collection window [s]")
    max_drain_s: float = Field(
        1_800.0, ge=0.0, le=86_400, description="extra time to let collected vehicles finish their trips [s]"
    )
    step_length_s: float = Field(0.1, gt=0.0, le=1.0, description="SUMO step length [s]")
    decision_interval_s: float = Field(
        1.0, gt=0.0, le=5.0, description="interval of MOBIL, yielding and controller decisions [s]"
    )
    detector_period_s: float = Field(60.0, gt=0.0, le=3_600, description="flow aggregation interval [s]")
    ttc_conflict_s: float = Field(1.5, gt=0.0, le=10.0, description="TTC below this is a conflict [s]")
    pet_conflict_s: float = Field(1.0, gt=0.0, le=10.0, description="PET below this is a conflict [s]")
    cav_scan_range_m: float = Field(100.0, gt=0.0, le=1_000.0, description="CAV communication range d_s [m]")
    lane_end_gap_acceptance: bool = Field(
        False, description="true: a CAV merger standing at the lane end whose game refuses every gap merges by "
        "gap acceptance alone (MOBIL's safety criterion, Eq 4), as human drivers and rule-based do; false: it "
        "waits for a game-approved gap (docs/decisions/trust_game.md, section 10)",
    )
    trust: TrustSpec = Field(default_factory=TrustSpec)
    learned_games: Literal["gate-every-proposal", "game-theory-egos", "every-proposal"] = Field(
        "gate-every-proposal", description="how a learned method with a game (trust-marl, marl-gt) plays it. "
        "gate-every-proposal: every proposed change needs its game's approval, and the game's planned "
        "accelerations (the ego's, its CAV follower's gap creation) run only for the egos game-theory plays for "
        "(the merge, ramp CAVs in the control zone, a proposal in the direction MOBIL wants); game-theory-egos: "
        "only those egos play, any other proposal is gated by the margins alone as marl's (0.4.2); "
        "every-proposal: every proposal plays, with its plans (0.4.1). docs/decisions/learning.md, 'Which "
        "proposals play a game'",
    )
    learned_accel_bound: Literal["safe", "idm"] = Field(
        "safe", description="the car-following bound of the learned methods' CAVs. safe: any acceleration that "
        "keeps them collision-free (safe_bound; their SUMO vType is Krauss with decel b and tau ρ, whose safe speed "
        "is collision avoidance only); idm: not above their own IDM acceleration (0.4.4; their vType is IDM, whose "
        "safe speed carries IDM's free-road term). docs/decisions/learning.md, 'The safety bound'",
    )
    safe_bound: SafeBoundSpec = Field(default_factory=SafeBoundSpec)
    policy_arithmetic: PolicyArithmetic = Field(
        "blas", description="how the learned methods' policy forward (and the sum of squares of "
        "accel_vs_idm_rms_mps2) runs its products. blas: numpy on its BLAS, whose kernel the CPU picks, so a learned "
        "run's last bits, and near capacity whole runs, differ between machines; fixed-order: one summation order "
        "without FMA contraction, the same bits on every x86-64 machine with FMA. docs/decisions/scaleout.md, "
        "'Determinism: what seeds what'",
    )
    policy_decision_interval_s: float = Field(
        1.0, gt=0.0, le=5.0,
        description="decision interval of the learned methods: acceleration and lane change together; unset: "
        "decision_interval_s (the game step). A whole number of steps dividing decision_interval_s (0.5 and 0.1 "
        "s selectable); lane changes still run only at the game steps. The paper fixes no decision rate (its "
        "10 Hz is the CAVs' communication rate, Section 5.1) [s]",
    )
    sim_time_budget_s: float | None = Field(
        None, gt=0.0, description="abort the episode when simulated time exceeds this [s]; None: no budget"
    )
    timespace: TimespaceSpec = Field(default_factory=TimespaceSpec)
    demand_profile: DemandProfileSpec | None = Field(
        None, description="time-varying demand per origin; None: constant demand at the job's density"
    )
    penetration_schedule: tuple[PenetrationStep, ...] = Field(
        (), description="steps of the CAV share after the job's penetration; empty: the job's penetration throughout"
    )

    @field_validator("penetration_schedule")
    @classmethod
    def _steps_increase(cls, steps: tuple[PenetrationStep, ...]) -> tuple[PenetrationStep, ...]:
        _check_times_increasing(steps, first_at_zero=False)
        return steps

    @model_serializer(mode="wrap")
    def _omit_unused_features(self, handler):
        """Leave the optional scenario features out of the dump while unused, so a spec without them keeps
        the job id and scenario hash it had before they existed (docs/decisions/scenario.md)."""
        data = handler(self)
        if isinstance(data, dict):
            if self.demand_profile is None:
                data.pop("demand_profile", None)
            if not self.penetration_schedule:
                data.pop("penetration_schedule", None)
            if not self.lane_end_gap_acceptance:
                data.pop("lane_end_gap_acceptance", None)
            if self.policy_arithmetic == "blas":
                data.pop("policy_arithmetic", None)
        return data

    @model_validator(mode="before")
    @classmethod
    def _policy_decides_at_the_game_step(cls, data):
        """An unset policy_decision_interval_s is decision_interval_s, whatever that is set to."""
        if isinstance(data, dict) and "policy_decision_interval_s" not in data and "decision_interval_s" in data:
            return {**data, "policy_decision_interval_s": data["decision_interval_s"]}
        return data

    @model_validator(mode="after")
    def _decision_is_whole_steps(self) -> ScenarioSpec:
        ratio = self.decision_interval_s / self.step_length_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError("decision_interval_s must be a whole multiple of step_length_s")
        steps = self.policy_decision_interval_s / self.step_length_s
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1 or round(ratio) % round(steps):
            raise ValueError("policy_decision_interval_s must be a whole number of steps (step_length_s) "
                             "dividing decision_interval_s")
        ratio = self.timespace.resolution_s / self.decision_interval_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError("timespace.resolution_s must be a whole multiple of decision_interval_s")
        return self

    @property
    def decision_every_steps(self) -> int:
        return int(round(self.decision_interval_s / self.step_length_s))

    @property
    def end_of_collection_s(self) -> float:
        return self.warmup_s + self.duration_s


class PolicyRef(_Frozen):
    """A learned method's checkpoint: its path and the sha256 of its bytes (part of the job's identity)."""

    path: str = Field(min_length=1, description="checkpoint file, relative to the working directory or absolute")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="content hash of the checkpoint file")


class MethodAlias(_Frozen):
    """A second row of a registered method in one matrix (docs/decisions/adversarial_trust.md, 'Two trust-marl
    rows in one matrix'): its name is listed in `methods` and labels its rows in every table; `method` drives
    its CAVs. Its checkpoint is the matrix's `policies.<alias>` (default: `method`'s), and `scenario` a partial
    override deep-merged into each variant's scenario for its jobs alone, e.g. `{trust: {update: asymmetric}}`."""

    method: MethodName = Field(description="the registered method that drives the alias's CAVs")
    scenario: dict[str, Any] = Field(
        default_factory=dict, description="partial scenario deep-merged into every variant's scenario for this "
        "alias's jobs (as a variant's override); empty: the matrix's scenarios as they are")


class MatrixSpec(_Frozen):
    """An experiment matrix: [variants x] methods x penetrations x densities x seeds."""

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    methods: list[MethodName] = Field(min_length=1)
    penetrations: list[Percent] = Field(min_length=1, description="CAV share [%]")
    densities: list[VehiclesPerHour] = Field(min_length=1, description="total demand [veh/h]")
    seeds: list[Seed] = Field(min_length=1)
    scenario: ScenarioSpec = Field(default_factory=ScenarioSpec)
    policies: dict[MethodName, str] = Field(
        default_factory=dict, description="learned method -> checkpoint path (default: policies/<method>/policy.pt)"
    )
    variants: list[ScenarioVariant] | None = Field(
        None, min_length=1, description="named partial scenario overrides, each deep-merged into `scenario` "
        "(a list of {name, <fields>...} or a mapping name -> fields); unset: no variant axis "
        "(spec/variants.py, docs/decisions/sweeps.md)",
    )
    sweep: dict[SweepPath, Any] | None = Field(
        None, min_length=1, description="dotted scenario path -> values (a list, or a mapping name -> value for "
        "whole objects), their Cartesian product; with `variants`, every variant is swept",
    )
    aliases: dict[MethodName, MethodAlias] | None = Field(
        None, min_length=1, description="name -> a registered method run as another row of the matrix, with its own "
        "checkpoint (`policies.<name>`) and scenario override; each name is listed in `methods` (MethodAlias)",
    )
    # The variant axis, built once at validation from the scenario as the matrix wrote it: a variant merges into
    # that, so that a field the file leaves unset stays unset (policy_decision_interval_s then follows a variant's
    # decision_interval_s). Two matrices are equal when their fields and these points are.
    _points: tuple[ScenarioPoint, ...] = PrivateAttr(())

    @field_validator("variants", mode="before")
    @classmethod
    def _variants_as_a_list(cls, data):
        return variants_from_input(data)

    @model_validator(mode="wrap")
    @classmethod
    def _every_variant_is_valid(cls, data, handler):
        """Every variant's whole scenario is valid, or the matrix is not (raised here, before any job exists)."""
        matrix = handler(data)
        if matrix is data:  # an instance passed on: validated, its points built, already
            return matrix
        written = data.get("scenario") if isinstance(data, dict) else None
        matrix._points = scenario_points(matrix.scenario, matrix.variants, matrix.sweep,
                                         written if isinstance(written, dict) else None)
        for name, alias in (matrix.aliases or {}).items():
            if alias.scenario:  # every variant's scenario under the alias's override is valid, or the matrix is not
                for label, scenario in matrix._labelled_scenarios():
                    matrix.alias_scenario(name, scenario, label)
        return matrix

    @model_validator(mode="after")
    def _no_duplicates(self) -> MatrixSpec:
        for axis in ("methods", "penetrations", "densities", "seeds"):
            values = getattr(self, axis)
            if len(set(values)) != len(values):
                raise ValueError(f"{axis} has duplicate entries")
        check_variant_names(self.variants or ())
        for name, alias in (self.aliases or {}).items():
            if name not in self.methods:
                raise ValueError(f"aliases.{name}: not in methods; list it there, or remove the alias")
            if alias.method == name or alias.method in (self.aliases or {}):
                raise ValueError(f"aliases.{name}.method: {alias.method} is an alias; name a registered method")
        return self

    def scenario_points(self) -> tuple[ScenarioPoint, ...]:
        """The variant axis: each label with its whole scenario; empty without `variants` and `sweep`."""
        return self._points

    def _labelled_scenarios(self) -> list[tuple[str | None, ScenarioSpec]]:
        return [(point.label, point.scenario) for point in self._points] or [(None, self.scenario)]

    def controller_of(self, method: str) -> str | None:
        """The registered method that drives `method`'s CAVs when it is an alias; None for a registered method."""
        alias = (self.aliases or {}).get(method)
        return alias.method if alias is not None else None

    def alias_scenario(self, method: str, scenario: ScenarioSpec, label: str | None = None) -> ScenarioSpec:
        """The scenario `method`'s jobs run on a variant's `scenario`: the alias's override merged in (as a
        variant's override merges into the matrix's), or `scenario` itself for a method without one."""
        alias = (self.aliases or {}).get(method)
        if alias is None or not alias.scenario:
            return scenario
        merged = deep_merged(None, scenario.model_dump(mode="json"), alias.scenario)
        where = f"variant {label}: " if label is not None else ""
        return validated_override(ScenarioSpec, merged, ("aliases", method, "scenario"), where)


class JobSpec(_Frozen):
    """One SUMO episode: everything that determines its output."""

    method: MethodName
    penetration: Percent
    density: VehiclesPerHour
    seed: Seed
    scenario: ScenarioSpec
    code_version: str
    policy: PolicyRef | None = None  # learned methods only: which checkpoint drives the CAVs
    # A matrix alias's job (MatrixSpec.aliases): `method` is the alias, its rows' label; this is the registered
    # method that drives its CAVs. None for every other job: exclude_none leaves it out of the hash.
    controller: MethodName | None = None
    # The label of the matrix variant whose scenario this is (spec/variants.py). None for a matrix without
    # variants: exclude_none leaves it out of the hash, so those jobs keep the ids they had before variants.
    variant: VariantLabel | None = None

    @property
    def controller_method(self) -> str:
        """The registered method that drives this job's CAVs: `controller` for an alias's job, else `method`."""
        return self.controller if self.controller is not None else self.method

    @property
    def job_id(self) -> str:
        """Content hash of the full spec: same spec, same id, same results.

        A learned method's checkpoint enters by its content hash, not its path: the same policy
        moved elsewhere is the same job, a retrained one is another.
        """
        spec = self.model_dump(mode="json", exclude_none=True)
        if "policy" in spec:
            spec["policy"] = {"sha256": spec["policy"]["sha256"]}
        payload = json.dumps(spec, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    @property
    def scenario_hash(self) -> str:
        payload = json.dumps(self.scenario.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(payload.encode()).hexdigest()[:16]
