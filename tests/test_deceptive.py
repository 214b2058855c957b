"""Deceptive drivers (issue 29, item 2; docs/decisions/deceptive_drivers.md): the spec keeps old job ids, the switch
is a pure function of position, time or encounters, every draw comes from the job's seed, and in real SUMO on the
tiny network a deceptive driver drives as a cooperative one before its switch and as an aggressive one after it,
the trust observer never learns its label, and the trust table reports its trust before and after the switch."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from same_tables import assert_same_tables
from test_episode import TINY, _job

import trustmarl_cli.episode.loop as episode_module
import trustmarl_cli.episode.stepper as stepper_module
from trustmarl_cli.episode.fleet import Fleet
from trustmarl_cli.episode.loop import plan_job_demand, run_episode
from trustmarl_cli.episode.stepper import EpisodeStepper
from trustmarl_cli.metrics.schema import TRUST_SCHEMA
from trustmarl_cli.spec import DriverPopulationSpec, GeometrySpec, JobSpec, ScenarioSpec
from trustmarl_cli.spec.models import DeceptionSpec
from trustmarl_cli.traffic.deception import switch_due
from trustmarl_cli.traffic.drivers import DECEPTIVE_STYLE, STYLE_CODE, sample_traits, switched_traits
from trustmarl_cli.traffic.human_driver import RoadState, yielding_accel

PACKAGE = Path(__file__).resolve().parents[1] / "trustmarl_cli"
DEFAULT_STYLES = DriverPopulationSpec().styles
COOPERATIVE, AGGRESSIVE = (DEFAULT_STYLES[name].model_dump() for name in ("cooperative", "aggressive"))
AFTER_FIELDS = ("desired_speed_mps", "time_headway_s", "max_accel_mps2", "politeness", "yield_from_m", "closes_gaps")
OLD_STYLE_FIELDS = {"share", "desired_speed_mps", "time_headway_s", "max_accel_mps2", "politeness", "yield_from_m",
                    "closes_gaps"}
INITIAL_TRUST = 0.5  # T_ij(0), Table 2
TRAITS = ("desired_speed", "time_headway", "max_accel", "politeness")
# The tiny network with 1 km more downstream: a minute of driving after a switch at the acceleration lane, so
# that the trust observer sees enough of both phases in one episode.
LONG = GeometrySpec(mainline_length_m=2500, merge_position_m=600, ramp_length_m=300)
FASTEST_MPS = 36.0  # traffic.drivers.DESIRED_SPEED_RANGE's top: the farthest anyone drives in a decision step [m]


def _population(deceptive_share: float = 0.3, **deception) -> DriverPopulationSpec:
    """The default mix with `deceptive_share` taken from the normal drivers; the deceptive ones' honest traits are a
    cooperative driver's, `deception` their DeceptionSpec fields."""
    styles = {name: spec.model_dump() for name, spec in DEFAULT_STYLES.items()}
    styles["normal"]["share"] -= deceptive_share
    styles["deceptive"] = {**COOPERATIVE, "share": deceptive_share, "deception": deception}
    return DriverPopulationSpec(styles=styles)


# ---------------------------------------------------------------------------------------------------- the spec
def test_a_default_scenario_dumps_exactly_as_before():
    """No deception key in the default dump, so every matrix keeps its job ids: those of the code before deceptive
    drivers, except for 0.6.0's `trust.evidence.cav_followers`. That one changed the default judging (a CAV follower
    by its own bound), so a default scenario's hash moved with it on purpose."""
    scenario = ScenarioSpec()
    dump = scenario.model_dump(mode="json")
    assert set(dump["drivers"]["styles"]) == {"cooperative", "normal", "aggressive"}
    for style in dump["drivers"]["styles"].values():
        assert set(style) == OLD_STYLE_FIELDS
    assert "decept" not in str(dump)
    job = JobSpec(method="human", penetration=50, density=900, seed=0, scenario=scenario, code_version="0")
    assert dump["trust"]["evidence"]["cav_followers"] == "by-own-law"
    assert (job.job_id, job.scenario_hash) == ("35dcc55b0bc3e55a", "3fcece39c8833bfd")


def test_a_deceptive_style_writes_its_switch_into_the_job_id():
    implied, written = _population(), _population(switch="position", switch_position_m=0.0)
    assert implied.styles["deceptive"].deception == DeceptionSpec()
    assert implied.model_dump(mode="json") == written.model_dump(mode="json")
    ids = {JobSpec(method="human", penetration=50, density=900, seed=0, code_version="0",
                   scenario=ScenarioSpec(drivers=drivers)).job_id
           for drivers in (DriverPopulationSpec(), implied, _population(switch_position_m=-300.0))}
    assert len(ids) == 3


def test_only_the_deceptive_style_switches():
    styles = {name: spec.model_dump() for name, spec in DEFAULT_STYLES.items()}
    styles["aggressive"]["deception"] = {}
    with pytest.raises(ValueError, match="only the deceptive style switches"):
        DriverPopulationSpec(styles=styles)


# ---------------------------------------------------------------------------------------------- pure functions
def test_switch_due_reference():
    position = np.array([-301.0, -300.0, 0.0, 12.0])  # relative to the start of the acceleration lane [m]
    since = np.array([0.0, 59.9, 60.0, 200.0])  # [s]
    encounters = np.array([0, 2, 3, 7])
    limits = dict(switch_position_m=-300.0, switch_after_s=60.0, switch_after_encounters=3)
    assert switch_due("position", position, since, encounters, **limits).tolist() == [False, True, True, True]
    assert switch_due("time", position, since, encounters, **limits).tolist() == [False, False, True, True]
    assert switch_due("encounters", position, since, encounters, **limits).tolist() == [False, False, True, True]
    with pytest.raises(ValueError, match="unknown switch trigger"):
        switch_due("mood", position, since, encounters, **limits)


def test_switched_traits_reference():
    """Same standard normal, the after-switch (mean, sd), clipped; the desired speed never falls."""
    noise = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, -1.0, 2.0, 3.0], [-20.0, 20.0, -20.0, -1.0]])
    spec = DeceptionSpec(desired_speed_mps=(31.5, 1.5), time_headway_s=(0.9, 0.1), max_accel_mps2=(1.4, 0.15),
                         politeness=(0.0, 0.02))
    honest_desired = np.array([28.5, 34.0, 20.0])
    after = switched_traits(noise, spec, honest_desired)
    np.testing.assert_allclose(after.desired_speed, [31.5, 34.0, 20.0])  # 33.0 < 34.0 keeps 34; -inf clips at 20
    np.testing.assert_allclose(after.time_headway, [0.9, 0.8, 2.5])  # clipped at 2.5 s
    np.testing.assert_allclose(after.max_accel, [1.4, 1.7, 0.5])  # clipped at 0.5 m/s^2
    np.testing.assert_allclose(after.politeness, [0.0, 0.06, 0.0])  # clipped at 0


def test_draws_are_the_seeds_and_leave_the_other_drivers_as_they_were():
    is_cav = np.random.default_rng(1).random(5_000) < 0.3
    population = _population(0.3)
    first, again = (sample_traits(np.random.default_rng(7), population, is_cav) for _ in range(2))
    for name in TRAITS:
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
        np.testing.assert_array_equal(getattr(first.switched, name), getattr(again.switched, name))
    np.testing.assert_array_equal(first.style, again.style)
    deceptive = first.style == DECEPTIVE_STYLE
    assert deceptive.mean() == pytest.approx(0.3 * 0.7, abs=0.02) and not (deceptive & is_cav).any()
    assert np.isnan(first.switched.time_headway[~deceptive]).all()
    assert (first.switched.desired_speed[deceptive] >= first.desired_speed[deceptive]).all()
    # a deceptive share of 0 draws the same drivers as a population without the style: no extra draw
    plain = sample_traits(np.random.default_rng(7), DriverPopulationSpec(), is_cav)
    none = sample_traits(np.random.default_rng(7), _population(0.0), is_cav)
    for name in ("style", *TRAITS):
        np.testing.assert_array_equal(getattr(plain, name), getattr(none, name))
    # a job's plan is a function of its spec
    job = _job(penetration=50, density=1200, drivers=population)
    plans = [plan_job_demand(job, 900.0) for _ in range(2)]
    np.testing.assert_array_equal(plans[0].traits.switched.max_accel, plans[1].traits.switched.max_accel)


def test_fleet_gives_the_honest_parameters_before_the_switch_and_the_switched_ones_after():
    job = _job(penetration=30, density=1200, drivers=_population(0.3, switch_position_m=0.0))
    plan = plan_job_demand(job, 900.0)
    fleet = Fleet(plan, job.scenario.drivers)
    slots = np.arange(plan.size)
    deceptive = plan.traits.style == DECEPTIVE_STYLE
    before = fleet.driver_params(slots)
    assert (before.yield_from_m[deceptive] == COOPERATIVE["yield_from_m"]).all()
    assert not before.closes_gaps[deceptive].any()
    np.testing.assert_array_equal(before.time_headway, plan.traits.time_headway)
    # half the drivers past the switch point: the deceptive ones among them switch, nobody else changes
    x = np.where(slots % 2 == 0, TINY.merge_position_m + 5.0, TINY.merge_position_m - 5.0)
    road = RoadState.build(np.ones(plan.size), x, np.full(plan.size, 25.0), np.full(plan.size, 5.0),
                           TINY.merge_position_m, TINY.merge_position_m + TINY.accel_lane_length_m)
    fleet.depart_s[:] = 0.0
    rows = fleet.switch_deceptive(slots, road, 10.0)
    switched = deceptive & (slots % 2 == 0)
    assert rows.tolist() == np.flatnonzero(switched).tolist()
    after = fleet.driver_params(slots)
    np.testing.assert_array_equal(after.time_headway[switched], plan.traits.switched.time_headway[switched])
    np.testing.assert_array_equal(after.time_headway[~switched], plan.traits.time_headway[~switched])
    assert np.isnan(after.yield_from_m[switched]).all() and after.closes_gaps[switched].all()
    assert not after.closes_gaps[deceptive & ~switched].any()
    np.testing.assert_array_equal(fleet.switch_x_m[switched], 5.0)
    # a switched driver never switches back, nor again
    road_back = RoadState.build(road.lane, np.full(plan.size, 0.0), road.speed, road.length, road.merge_start_x,
                                road.accel_lane_end_x)
    assert fleet.switch_deceptive(slots, road_back, 11.0).size == 0
    assert (fleet.switch_s[switched] == 10.0).all()
    assert fleet.switched_before(slots, 10.0).sum() == 0 and fleet.switched_before(slots, 11.0).sum() == switched.sum()


def test_trust_totals_split_deceptive_observations_by_the_switch():
    from trustmarl_cli.metrics.trust_totals import TrustTotals

    totals = TrustTotals(warmup_s=0.0, end_s=120.0, interval_s=60.0)
    group = np.array([DECEPTIVE_STYLE, DECEPTIVE_STYLE, DECEPTIVE_STYLE, STYLE_CODE["aggressive"]])
    trust = np.array([0.9, 0.7, 0.2, 0.3])
    totals.add_observations(10.0, group, np.zeros(4, dtype=np.int64), np.ones(4), trust,
                            switched=np.array([False, False, True, True]))  # only a deceptive one's switch counts
    totals.add_observations(70.0, group[:1], np.zeros(1, dtype=np.int64), np.zeros(1), np.array([0.1]))
    columns = totals.interval_columns()
    np.testing.assert_allclose(columns["mean_trust_deceptive_before"], [0.8, 0.1])
    np.testing.assert_allclose(columns["mean_trust_deceptive_after"], [0.2, np.nan])
    np.testing.assert_allclose(columns["mean_trust_deceptive"], [0.6, 0.1])
    assert columns["n_trust_deceptive_before"].tolist() == [2, 1]
    assert columns["n_trust_deceptive_after"].tolist() == [1, 0]
    np.testing.assert_allclose(columns["mean_trust_aggressive"], [0.3, np.nan])


def test_the_trust_observer_imports_nothing_that_knows_a_style():
    """The observer's modules read behaviour only: neither the traits, nor the fleet, nor the switch."""
    knows_style = {"trustmarl_cli.traffic.drivers", "trustmarl_cli.traffic.deception", "trustmarl_cli.episode.fleet",
                   "trustmarl_cli.metrics.trust_totals"}
    for name in ("trust_observer", "trust_roles", "trust_kernel", "trust_loop"):
        tree = ast.parse((PACKAGE / "episode" / f"{name}.py").read_text())
        imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        assert not imported & knows_style, name


# ------------------------------------------------------------------------------------------------- real SUMO
class _Recorded:
    """Every human-model decision step of an episode: its time, slots, and which drivers yielded or closed a gap
    (the reference `yielding_accel` on the same road and parameters), plus the stepper (its fleet)."""

    def __init__(self):
        self.steps: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.stepper: EpisodeStepper | None = None
        self.slots = np.zeros(0, dtype=np.int64)  # the slots of the last `Fleet.driver_params`: the road's rows


def _run_recorded(monkeypatch, job) -> tuple[dict, _Recorded]:
    record = _Recorded()
    fused = stepper_module.human_decisions_fused

    class Kept(EpisodeStepper):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            record.stepper = self
            driver_params = self.fleet.driver_params

            def kept_slots(slots):
                record.slots = slots.copy()
                return driver_params(slots)

            self.fleet.driver_params = kept_slots

    def recording(road, params):
        human = fused(road, params)
        _, yields, closes, _ = yielding_accel(road, params, human.car_following_accel, human.own)
        stepper = record.stepper
        record.steps.append((stepper.time_s, record.slots, yields, closes, human.merge_encounter.copy()))
        return human

    monkeypatch.setattr(episode_module, "EpisodeStepper", Kept)
    monkeypatch.setattr(stepper_module, "human_decisions_fused", recording)
    return run_episode(job), record


def _phases(record: _Recorded):
    """Per deceptive driver-step: (yields, closes, switched) pooled over the episode."""
    fleet = record.stepper.fleet
    deceptive = fleet.plan.traits.style == DECEPTIVE_STYLE
    out = []
    for time_s, slots, yields, closes, _ in record.steps:
        mine = deceptive[slots]
        switched = fleet.switch_s[slots[mine]] <= time_s  # switched at this step or before: drove switched
        out.append((yields[mine], closes[mine], switched))
    return (np.concatenate(column) for column in zip(*out))


def _pooled(trust: pd.DataFrame, group: str) -> tuple[float, int]:
    n = trust[f"n_trust_{group}"].to_numpy()
    mean = np.nan_to_num(trust[f"mean_trust_{group}"].to_numpy())
    return (float((mean * n).sum() / n.sum()) if n.sum() else float("nan")), int(n.sum())


@pytest.fixture(scope="module")
def deceptive_mix():
    """human method (trust only observes), 50 % CAVs, 1200 veh/h, 30 % deceptive, switch at the acceleration lane,
    on the LONG network."""
    mp = pytest.MonkeyPatch()
    try:
        return _run_recorded(mp, _job(method="human", penetration=50, density=1200, duration_s=900, geometry=LONG,
                                      drivers=_population(0.3, switch="position", switch_position_m=0.0)))
    finally:
        mp.undo()


def test_the_position_switch_happens_where_the_spec_says(deceptive_mix):
    tables, record = deceptive_mix
    fleet = record.stepper.fleet
    deceptive = fleet.plan.traits.style == DECEPTIVE_STYLE
    switched = ~np.isnan(fleet.switch_s)
    assert switched.sum() >= 30 and not (switched & ~deceptive).any()
    # at the first decision step at or past the point: within one decision interval's travel of it
    assert (fleet.switch_x_m[switched] >= 0.0).all()
    assert (fleet.switch_x_m[switched] <= FASTEST_MPS * _job().scenario.decision_interval_s).all()
    vehicles = tables["vehicles"].to_pandas()
    mine = vehicles[vehicles["style"] == "deceptive"]
    assert mine.finished.all() and mine.switch_s.notna().all()  # every one that drove past the point switched
    assert vehicles[vehicles["style"] != "deceptive"].switch_s.isna().all()
    np.testing.assert_array_equal(mine.switch_s.to_numpy(), fleet.switch_s[[fleet.slot_of[v] for v in mine.vehicle_id]])


def test_deceptive_drivers_yield_before_the_switch_and_close_gaps_after(deceptive_mix):
    """Deceptive yielding and late blocking: it yields to mergers on the approach, then, from the acceleration lane
    on, where the mergers beside it are committed, it closes their gaps (the aggressive drivers of the same episode
    close gaps about as rarely: a merger must be at most 40 m ahead, GAP_CLOSING_HORIZON_M)."""
    yields, closes, switched = _phases(deceptive_mix[1])
    assert yields[~switched].sum() >= 10 and not closes[~switched].any()  # a cooperative driver: yields, never closes
    assert closes[switched].sum() >= 2 and not yields[switched].any()  # an aggressive one: closes, never yields


def test_trust_rises_before_the_switch_and_falls_after(deceptive_mix):
    trust = deceptive_mix[0]["trust"].to_pandas()
    assert set(TRUST_SCHEMA.names) <= set(trust.columns)
    before, n_before = _pooled(trust, "deceptive_before")
    after, n_after = _pooled(trust, "deceptive_after")
    overall, n = _pooled(trust, "deceptive")
    assert n_before >= 10 and n_after >= 30 and n == n_before + n_after
    assert overall == pytest.approx((before * n_before + after * n_after) / n)
    assert before > INITIAL_TRUST and after < before - 0.15
    assert (trust.n_trust_deceptive == trust.n_trust_deceptive_before + trust.n_trust_deceptive_after).all()


def test_the_time_and_encounter_switches_happen_where_the_spec_says(monkeypatch):
    step = _job().scenario.decision_interval_s
    tables, record = _run_recorded(monkeypatch, _job(penetration=50, density=1200, duration_s=300,
                                                      drivers=_population(0.3, switch="time", switch_after_s=20.0)))
    fleet = record.stepper.fleet
    switched = ~np.isnan(fleet.switch_s)
    since = fleet.switch_s[switched] - fleet.depart_s[switched]
    assert switched.sum() >= 10 and (since >= 20.0 - 1e-9).all() and (since < 20.0 + step + 1e-9).all()

    # few mainline drivers meet a merger for two decision steps: a busy ramp and 15 min for enough of them
    tables, record = _run_recorded(monkeypatch, _job(penetration=50, density=1500, duration_s=900, ramp_share=0.35,
                                                      drivers=_population(0.3, switch="encounters",
                                                                          switch_after_encounters=2)))
    fleet = record.stepper.fleet
    deceptive = fleet.plan.traits.style == DECEPTIVE_STYLE
    encounters_before = np.zeros(fleet.size, dtype=np.int64)  # encounter steps before each driver's switch
    for time_s, slots, _, _, encounter in record.steps:
        counted = ~(fleet.switch_s[slots] <= time_s)  # counted unless it had switched by this step
        np.add.at(encounters_before, slots[counted & encounter], 1)
    switched = ~np.isnan(fleet.switch_s)
    assert switched.sum() >= 3 and not (switched & ~deceptive).any()
    assert (encounters_before[switched] == 2).all()
    assert (encounters_before[deceptive & ~switched] < 2).all()


def _same_but_the_label(got: dict, want: dict, label: str, as_label: str) -> None:
    """The two episodes' tables agree in every column, the style labels and the switch times aside; the trust
    table's `label` columns are the other's `as_label` ones."""
    names = {label: as_label}
    vehicles = [tables["vehicles"].to_pandas() for tables in (got, want)]
    assert (vehicles[0]["style"] == label).sum() > 10
    relabelled = vehicles[0]["style"].replace(names)
    assert (relabelled == vehicles[1]["style"]).all()
    followers = vehicles[0]["merge_follower_style"].replace(names)
    assert (followers == vehicles[1]["merge_follower_style"]).all()
    ignore = ["job_id", "style", "merge_follower_style", "switch_s"]
    pd.testing.assert_frame_equal(vehicles[0].drop(columns=ignore), vehicles[1].drop(columns=ignore), check_exact=True)
    trust = [tables["trust"].to_pandas() for tables in (got, want)]
    for mine, theirs in names.items():
        for kind in ("mean", "n"):
            pd.testing.assert_series_equal(trust[0][f"{kind}_trust_{mine}"], trust[1][f"{kind}_trust_{theirs}"],
                                           check_names=False, check_exact=True)
    involved = {*names, *names.values()}
    others = [c for c in trust[0].columns if not any(n in c for n in involved) and c != "job_id"]
    pd.testing.assert_frame_equal(trust[0][others], trust[1][others], check_exact=True)
    flows = [tables["flows"].to_pandas().drop(columns="job_id") for tables in (got, want)]
    pd.testing.assert_frame_equal(flows[0], flows[1], check_exact=True)


def _relabelled(style: str, name: str, spec: dict) -> DriverPopulationSpec:
    """The default mix with `style`'s share given to `name` driving by `spec`. Styles are drawn in style-code order
    (traffic/drivers.py: sample_traits), so the same drivers draw the same traits only where `name` sorts into
    `style`'s slot: deceptive (the last code) into aggressive's."""
    return DriverPopulationSpec(styles={
        (name if key == style else key): ({**spec, "share": value.share} if key == style else value)
        for key, value in DEFAULT_STYLES.items()})


def test_the_observer_never_reads_the_label():
    """Deceptive drivers that drive as aggressive ones in both phases (they switch, to the same traits) against
    aggressive drivers: trust-sensitive-hv's CAVs play on trust, so a label that reached δ or T_ij would change
    the trust table and the driving; neither changes."""
    after = {field: AGGRESSIVE[field] for field in AFTER_FIELDS}
    drivers = {"deceptive": _relabelled("aggressive", "deceptive",
                                        {**AGGRESSIVE, "deception": {"switch_position_m": -200.0, **after}}),
               "aggressive": DriverPopulationSpec()}
    got, want = (run_episode(_job(method="trust-sensitive-hv", penetration=50, density=1200, duration_s=300,
                                  drivers=drivers[name])) for name in ("deceptive", "aggressive"))
    assert got["vehicles"].to_pandas().switch_s.notna().sum() > 10  # they did switch
    _same_but_the_label(got, want, "deceptive", "aggressive")


def test_a_deceptive_driver_that_never_switches_drives_as_a_cooperative_one():
    """Normal drivers and deceptive ones with cooperative traits whose switch is never reached, against the same
    normal drivers and the same cooperative traits under an honest label. Styles are drawn in code order, so the
    honest twin's label must sort into the deceptive slot, after 'normal' (whose yielding the CAVs copy): it is
    'aggressive', with the cooperative spec; only the label differs."""
    normal = DEFAULT_STYLES["normal"].model_copy(update={"share": 0.7})
    cooperative = DEFAULT_STYLES["cooperative"].model_copy(update={"share": 0.3})
    deceptive = DriverPopulationSpec.model_validate({"styles": {
        "normal": normal.model_dump(),
        "deceptive": {**cooperative.model_dump(), "deception": {"switch_position_m": 5_000.0}}}})
    honest = DriverPopulationSpec(styles={"normal": normal, "aggressive": cooperative})
    got, want = (run_episode(_job(method="trust-sensitive-hv", penetration=50, density=1200, duration_s=300,
                                  drivers=drivers)) for drivers in (deceptive, honest))
    assert got["vehicles"].to_pandas().switch_s.isna().all()
    _same_but_the_label(got, want, "deceptive", "aggressive")


def test_same_job_same_tables():
    job = _job(method="trust-sensitive-hv", penetration=50, density=1200, duration_s=300, drivers=_population(0.3))
    assert_same_tables(run_episode(job), run_episode(job))


def test_a_population_without_deceptive_drivers_has_no_deceptive_trust():
    trust = run_episode(_job(method="human", penetration=50, density=900, duration_s=180))["trust"].to_pandas()
    assert (trust.n_trust_deceptive == 0).all() and trust.mean_trust_deceptive_before.isna().all()
    assert STYLE_CODE["deceptive"] == DECEPTIVE_STYLE and STYLE_CODE["cav"] == DECEPTIVE_STYLE - 1


# ------------------------------------------------------------------------------------------- report and results
def test_the_report_shows_trust_towards_deceptive_drivers_before_and_after(tmp_path):
    from test_report import EPISODES_SCHEMA, _row, _write

    from trustmarl_cli.report import build_report
    from trustmarl_cli.report.build import deceptive_trust

    root = tmp_path / "results"
    for method, deceptive in (("rule-based", False), ("trust-sensitive-hv", True)):
        for seed in (0, 1):
            job_id = f"{method}-{seed}"
            _write(root, "episodes", method, 50, 1200, seed, job_id,
                   pa.Table.from_pylist([_row(EPISODES_SCHEMA, {"job_id": job_id})], schema=EPISODES_SCHEMA))
            rows = []
            for i in range(3):
                values = {"job_id": job_id, "begin_s": 60.0 * i, "end_s": 60.0 * (i + 1), "n_observations": 10,
                          "mean_trust_deceptive_before": 0.8, "n_trust_deceptive_before": 2 * deceptive,
                          "mean_trust_deceptive_after": 0.2 + 0.1 * seed, "n_trust_deceptive_after": 1 * deceptive,
                          "mean_trust_deceptive": 0.6, "n_trust_deceptive": 3 * deceptive}
                rows.append(_row(TRUST_SCHEMA, values))
            _write(root, "trust", method, 50, 1200, seed, job_id, pa.Table.from_pylist(rows, schema=TRUST_SCHEMA))
    text = build_report(root, tmp_path / "out").read_text()
    assert "Trust towards deceptive drivers before and after their switch" in text
    assert "| trust-sensitive-hv | 0.800 | 12 | 0.250 | 6 |" in text  # after: (3 x 0.2 + 3 x 0.3) / 6
    assert "| rule-based | 0.800" not in text  # no deceptive driver observed: no row
    summary = pd.read_csv(tmp_path / "out" / "trust_deceptive.csv")
    assert summary.method.tolist() == ["trust-sensitive-hv"]
    assert deceptive_trust(pd.DataFrame({"method": ["x"]})).empty  # a trust table without the columns


def test_trust_and_vehicles_files_written_before_deceptive_drivers_still_conform_and_load(tmp_path):
    from fakes import fake_tables, make_job

    from trustmarl_cli.metrics.schema import ADDED_COLUMNS
    from trustmarl_cli.report.load import load_table
    from trustmarl_cli.run import store

    job = make_job(method="human", penetration=0.0)
    paths = store.write_job_tables(tmp_path, job, fake_tables(job))
    for table in ("trust", "vehicles"):
        data = pq.ParquetFile(paths[table]).read()
        old = data.drop(list(ADDED_COLUMNS[table]))
        pq.write_table(old.replace_schema_metadata(data.schema.metadata), paths[table])
    assert store.check_job(tmp_path, job).state == "finished"
    trust = load_table(tmp_path, "trust", warnings_out=(warnings := []))
    assert warnings == [] and (trust.n_trust_deceptive_after == 0).all() and trust.mean_trust_deceptive.isna().all()
    assert load_table(tmp_path, "vehicles").switch_s.isna().all()
