"""The non-learning methods of issue 3 run in SUMO, play games, and cooperate more with more CAVs."""

from __future__ import annotations

import pytest
from test_episode import _job

from trustmarl_cli.control import available_methods
from trustmarl_cli.episode.loop import run_episode

GAME_METHODS = ("game-theory", "trust-sensitive-hv")


def test_methods_are_registered_next_to_rule_based():
    assert {"rule-based", *GAME_METHODS} <= set(available_methods())


@pytest.fixture(scope="module")
def runs():
    return {(m, p): run_episode(_job(method=m, penetration=p, density=900, duration_s=900))
            for m in GAME_METHODS for p in (30, 100)}


@pytest.mark.parametrize("method", GAME_METHODS)
def test_method_runs_safely_and_plays_games(runs, method):
    for penetration in (30, 100):
        tables = runs[(method, penetration)]
        episode = tables["episodes"].to_pylist()[0]
        assert episode["n_teleports"] == 0 and episode["n_collisions"] == 0
        assert episode["n_merges"] > 10
        assert tables["trust"].to_pandas().n_games.sum() > 0


@pytest.mark.parametrize("method", GAME_METHODS)
def test_cooperative_game_share_grows_with_penetration(runs, method):
    share = {}
    for penetration in (30, 100):
        trust = runs[(method, penetration)]["trust"].to_pandas()
        share[penetration] = trust.n_cooperative_games.sum() / trust.n_games.sum()
    assert share[100] > share[30]
