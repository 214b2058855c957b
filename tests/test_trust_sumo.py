"""Trust and rewards observed in real SUMO episodes on the tiny network (issue 3, section 6).

Followers are scripted through single-style human populations: every human
of a 'cooperative' population yields to mergers (the driver model of
traffic/human_driver.py), every human of an 'aggressive' one closes the gap.
The assertions compare what the tracker observed for those followers, so they
fail if δ stops seeing the difference.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_episode import _job, _single_style

import trustmarl_cli.run.episode as episode_module
from trustmarl_cli.metrics.schema import TRUST_SCHEMA
from trustmarl_cli.run.episode import run_episode
from trustmarl_cli.trust.tracker import ROLES, TrustTracker

FOLLOWER = ROLES.index("target_follower")
STYLE_CODE = {"cooperative": 0, "normal": 1, "aggressive": 2}
TAU = 0.4


def _run_with_tracker(monkeypatch, job):
    made: list[TrustTracker] = []

    class Kept(TrustTracker):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(episode_module, "TrustTracker", Kept)
    return run_episode(job), made[-1]


def _pooled(trust, group):
    n = trust[f"n_trust_{group}"].to_numpy()
    mean = np.nan_to_num(trust[f"mean_trust_{group}"].to_numpy())
    return float((mean * n).sum() / n.sum()), int(n.sum())


@pytest.fixture(scope="module")
def single_style():
    """human method (trust only observes), 30 % CAVs, 1200 veh/h, one population per style."""
    mp = pytest.MonkeyPatch()
    runs = {}
    try:
        for style in ("cooperative", "aggressive"):
            job = _job(method="human", penetration=30, density=1200, duration_s=900, drivers=_single_style(style))
            runs[style] = _run_with_tracker(mp, job)
    finally:
        mp.undo()
    return runs


def test_yielding_followers_earn_delta_one_and_rising_trust(single_style):
    tables, tracker = single_style["cooperative"]
    counts = tracker.role_counts[FOLLOWER, STYLE_CODE["cooperative"]]  # (δ = 0, δ = 1)
    assert counts.sum() >= 15  # enough scripted interactions to judge
    assert counts[1] / counts.sum() > 0.8
    trust, n = _pooled(tables["trust"].to_pandas(), "cooperative")
    assert trust > 0.6  # rose clearly above the initial T(0) = 0.5


def test_gap_closing_followers_earn_delta_zero_and_falling_trust(single_style):
    tables, tracker = single_style["aggressive"]
    counts = tracker.role_counts[FOLLOWER, STYLE_CODE["aggressive"]]
    assert counts.sum() >= 15
    assert counts[0] / counts.sum() > 0.6
    trust, n = _pooled(tables["trust"].to_pandas(), "aggressive")
    assert trust < TAU  # fell below T(0) = 0.5 and below τ


def test_trust_separates_the_styles_in_a_mixed_population():
    tables = run_episode(_job(method="game-theory", penetration=30, density=1200, duration_s=900))
    trust = tables["trust"].to_pandas()
    cooperative, n_coop = _pooled(trust, "cooperative")
    aggressive, n_aggr = _pooled(trust, "aggressive")
    assert n_coop >= 5 and n_aggr >= 5
    assert aggressive < TAU < cooperative


def test_trust_table_and_reward_columns(single_style):
    tables, _ = single_style["cooperative"]
    trust = tables["trust"]
    assert trust.schema.equals(TRUST_SCHEMA)
    frame = trust.to_pandas()
    assert len(frame) == 15  # 900 s of collection in 60 s intervals
    assert (frame.begin_s.diff().dropna() == 60).all() and frame.begin_s.iloc[0] == 60
    episode = tables["episodes"].to_pylist()[0]
    assert 0.0 <= episode["mean_lambda"] <= 1.0
    assert episode["mean_reward_self"] < 0  # every self-reward term is <= 0
    assert np.isfinite(episode["mean_reward_coop"]) and np.isfinite(episode["mean_reward_total"])
    assert frame.n_games.sum() == 0  # the human method plays no games


def test_rewards_are_nan_without_cavs():
    episode = run_episode(_job(method="human", penetration=0, density=300, duration_s=300))["episodes"].to_pylist()[0]
    assert np.isnan(episode["mean_lambda"]) and np.isnan(episode["mean_reward_total"])
