"""Trust observed in real SUMO episodes on the tiny network (issue 7, section 1).

The styles of tests/test_episode.py's populations behave differently by
construction (traffic/human_driver.py: cooperative drivers yield and keep long
headways, aggressive ones close gaps and follow closely). These tests fail if
the δ of trust/evidence.py stops seeing the difference, if trust is observed
too rarely, or if trust orders the styles the wrong way round.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_episode import _job, _single_style

import trustmarl_cli.episode.loop as episode_module
from trustmarl_cli.metrics.schema import TRUST_SCHEMA
from trustmarl_cli.metrics.trust_totals import ROLE_NAMES
from trustmarl_cli.episode.trust_observer import ROLES
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.episode.stepper import EpisodeStepper

STYLE_CODE = {"cooperative": 0, "normal": 1, "aggressive": 2}
TAU = 0.4
INITIAL_TRUST = 0.5
T_90 = 2.132  # Student t quantile for a two-sided 90 % interval with 4 degrees of freedom


def _run_keeping_stepper(monkeypatch, job):
    made: list[EpisodeStepper] = []

    class Kept(EpisodeStepper):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(episode_module, "EpisodeStepper", Kept)
    return run_episode(job), made[-1]


def _pooled(trust, group):
    """Observation-weighted mean trust towards one group, and the number of observations."""
    n = trust[f"n_trust_{group}"].to_numpy()
    mean = np.nan_to_num(trust[f"mean_trust_{group}"].to_numpy())
    return (float((mean * n).sum() / n.sum()) if n.sum() else float("nan")), int(n.sum())


def test_observer_and_table_agree_on_role_names():
    assert ROLES == ROLE_NAMES


@pytest.fixture(scope="module")
def mixed():
    """human method (trust only observes), 55 % CAVs, 1200 veh/h, the default style mix, 15 min."""
    mp = pytest.MonkeyPatch()
    try:
        return _run_keeping_stepper(mp, _job(method="human", penetration=55, density=1200, duration_s=900))
    finally:
        mp.undo()


def test_every_style_is_observed_often_and_in_several_roles(mixed):
    tables, stepper = mixed
    trust = tables["trust"].to_pandas()
    for style in STYLE_CODE:
        assert _pooled(trust, style)[1] >= 20, style  # dozens of observations, not a handful
    counts = stepper.totals.role_delta_counts.sum(axis=(1, 2))
    for role in ("target_follower", "cut_in", "close_follower"):
        assert counts[ROLES.index(role)] > 0, role


def test_trust_orders_the_styles_in_mixed_traffic(mixed):
    trust = mixed[0]["trust"].to_pandas()
    cooperative, normal, aggressive = (_pooled(trust, s)[0] for s in STYLE_CODE)
    assert aggressive < TAU < min(cooperative, normal)
    assert aggressive < normal


def test_the_asymmetric_update_keeps_aggressive_drivers_below_tau_and_the_others_at_or_above(mixed):
    """The decision in force ("trust must put aggressive drivers below τ and the others at or above it") under
    the robust update (docs/decisions/robust_trust.md). The human method's CAVs do not read trust, so both
    updates judge the same traffic: the same observations, each style's trust lower under the asymmetric one."""
    robust = run_episode(_job(method="human", penetration=55, density=1200, duration_s=900,
                              trust={"update": "asymmetric"}))["trust"].to_pandas()
    eq17 = mixed[0]["trust"].to_pandas()
    cooperative, normal, aggressive = (_pooled(robust, s)[0] for s in STYLE_CODE)
    assert aggressive < TAU <= min(cooperative, normal)
    assert aggressive < normal
    for style in STYLE_CODE:
        assert _pooled(robust, style)[1] == _pooled(eq17, style)[1], style
        assert _pooled(robust, style)[0] < _pooled(eq17, style)[0], style


def test_fleet_shared_trust_pools_the_same_judgements_and_keeps_the_styles_apart(monkeypatch, mixed):
    """`trust.sharing: fleet` (docs/decisions/trust_sharing.md): the human method's CAVs do not read trust, so both
    readings judge the same traffic. The same judgements (role by role, δ by δ) go into one T_j per vehicle, which
    still puts aggressive drivers below τ and the others at or above it, and which differs from the pairs' T_ij."""
    tables, stepper = _run_keeping_stepper(monkeypatch, _job(method="human", penetration=55, density=1200,
                                                             duration_s=900, trust={"sharing": "fleet"}))
    pairwise_tables, pairwise = mixed
    assert np.array_equal(stepper.totals.role_delta_counts, pairwise.totals.role_delta_counts)
    fleet, pairs = tables["trust"].to_pandas(), pairwise_tables["trust"].to_pandas()
    cooperative, normal, aggressive = (_pooled(fleet, s)[0] for s in STYLE_CODE)
    assert aggressive < TAU <= min(cooperative, normal)
    assert any(abs(_pooled(fleet, s)[0] - _pooled(pairs, s)[0]) > 1e-3 for s in STYLE_CODE)


def test_single_style_populations_are_separated_over_seeds():
    """Non-overlapping 90 % confidence intervals of per-episode trust over 5 seeds, in the style order."""
    intervals = {}
    for style in STYLE_CODE:
        values = []
        for seed in range(5):
            job = _job(method="human", penetration=50, density=1200, seed=seed, duration_s=900,
                       drivers=_single_style(style))
            values.append(_pooled(run_episode(job)["trust"].to_pandas(), style)[0])
        values = np.array(values)
        half = T_90 * values.std(ddof=1) / np.sqrt(values.size)
        intervals[style] = (values.mean() - half, values.mean() + half)
    assert intervals["aggressive"][1] < intervals["normal"][0], intervals
    assert intervals["normal"][1] < intervals["cooperative"][0], intervals
    assert intervals["aggressive"][1] < INITIAL_TRUST, intervals  # fell below T(0) in every seed's reach


def test_yielding_followers_earn_delta_one_and_gap_closers_delta_zero():
    follower = ROLES.index("target_follower")
    mp = pytest.MonkeyPatch()
    try:
        share = {}
        for style in ("cooperative", "aggressive"):
            job = _job(method="human", penetration=70, density=1200, duration_s=900, drivers=_single_style(style))
            counts = _run_keeping_stepper(mp, job)[1].totals.role_delta_counts[follower, STYLE_CODE[style]]
            assert counts.sum() >= 15, style  # enough merges to judge
            share[style] = counts[1] / counts.sum()
    finally:
        mp.undo()
    assert share["cooperative"] > 0.7 and share["aggressive"] < 0.4, share


def test_trust_table_and_reward_columns(mixed):
    tables, _ = mixed
    trust = tables["trust"]
    assert trust.schema.equals(TRUST_SCHEMA)
    frame = trust.to_pandas()
    assert len(frame) == 15  # 900 s of collection in 60 s intervals
    assert (frame.begin_s.diff().dropna() == 60).all() and frame.begin_s.iloc[0] == 60
    roles = frame[[f"n_obs_{r}" for r in ROLES]].sum(axis=1)
    assert (roles == frame.n_observations).all()
    episode = tables["episodes"].to_pylist()[0]
    assert 0.0 <= episode["mean_lambda"] <= 1.0
    assert episode["mean_reward_self"] < 0  # every self-reward term is <= 0
    assert np.isfinite(episode["mean_reward_coop"]) and np.isfinite(episode["mean_reward_total"])
    assert frame.n_games.sum() == 0  # the human method plays no games


def test_rewards_are_nan_without_cavs():
    episode = run_episode(_job(method="human", penetration=0, density=300, duration_s=300))["episodes"].to_pylist()[0]
    assert np.isnan(episode["mean_lambda"]) and np.isnan(episode["mean_reward_total"])
