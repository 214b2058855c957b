"""Trust, games and rewards aggregated for the `trust` table and the episode row.

The observer (`episode.trust_observer`) and the stepper hand over what happened
at each step; this module bins it by trust-table interval and by the true style
of the trusted vehicle. The style is used here only, for reporting: no δ, trust
value or decision ever reads it (docs/decisions/trust_integration.md). A deceptive
driver's observations are binned before or after its switch
(docs/decisions/deceptive_drivers.md).
"""

from __future__ import annotations

import math

import numpy as np

# Reporting groups of the trusted vehicle: its style code (traffic.drivers.STYLE_NAMES: cooperative, normal,
# aggressive, CAV, deceptive), a deceptive driver's code standing for "before its switch", then one more group for
# a deceptive driver after it.
DECEPTIVE_BEFORE = 4  # traffic.drivers.DECEPTIVE_STYLE
DECEPTIVE_AFTER = 5
N_GROUPS = 6
ROLE_NAMES = ("target_follower", "cut_in", "close_follower", "leader_brake")  # episode.trust_observer.ROLES


def reporting_group(group: np.ndarray, switched: np.ndarray | None) -> np.ndarray:
    """The trusted vehicles' reporting groups: a deceptive driver that had switched (`switched`, None: nobody had)
    counts as DECEPTIVE_AFTER, every other vehicle as its style code."""
    if switched is None:
        return group
    return np.where((group == DECEPTIVE_BEFORE) & switched, DECEPTIVE_AFTER, group)


class TrustTotals:
    """Sums per trust-table interval (rows) plus whole-episode means over CAV decision steps."""

    def __init__(self, *, warmup_s: float, end_s: float, interval_s: float):
        self.warmup_s, self.end_s, self.interval_s = float(warmup_s), float(end_s), float(interval_s)
        n = max(1, math.ceil((end_s - warmup_s) / interval_s - 1e-9))
        self.n = n
        self.trust_sum = np.zeros((n, N_GROUPS))  # T_ij right after each δ observation, by j's group
        self.trust_count = np.zeros((n, N_GROUPS), dtype=np.int64)
        self.role_count = np.zeros((n, len(ROLE_NAMES)), dtype=np.int64)
        self.observations = np.zeros(n, dtype=np.int64)
        self.cooperative_observations = np.zeros(n, dtype=np.int64)
        self.games = np.zeros(n, dtype=np.int64)
        self.cooperative_games = np.zeros(n, dtype=np.int64)
        self.trust_typed_games = np.zeros(n, dtype=np.int64)  # games typed by trust, solved again without it
        self.trust_changed_games = np.zeros(n, dtype=np.int64)  # of those, the ones trust changed
        self.lambda_sum = np.zeros(n)
        self.reward_sum = np.zeros(n)
        self.agent_steps = np.zeros(n, dtype=np.int64)
        self.sums = {"lambda": 0.0, "self": 0.0, "coop": 0.0, "total": 0.0}
        self.total_agent_steps = 0
        # whole-episode δ observations by role, group of j and δ (diagnostics and tests; warm-up included)
        self.role_delta_counts = np.zeros((len(ROLE_NAMES), N_GROUPS, 2), dtype=np.int64)

    def _interval(self, time_s: float) -> int:
        if not self.warmup_s <= time_s < self.end_s:
            return -1
        return min(int((time_s - self.warmup_s) // self.interval_s), self.n - 1)

    def add_observations(self, time_s: float, group: np.ndarray, role: np.ndarray, delta: np.ndarray,
                         trust: np.ndarray, switched: np.ndarray | None = None) -> None:
        """δ observations of one step: the trusted vehicle's group (its style code), role, δ and the updated T_ij;
        `switched`: whether a deceptive trusted vehicle had switched before this step (None: nobody had)."""
        if not delta.size:
            return
        group = reporting_group(group, switched)
        flat = (role * N_GROUPS + group) * 2 + delta.astype(np.int64)
        self.role_delta_counts += np.bincount(flat, minlength=self.role_delta_counts.size).reshape(
            self.role_delta_counts.shape)
        k = self._interval(time_s)
        if k < 0:
            return
        self.trust_sum[k] += np.bincount(group, weights=trust, minlength=N_GROUPS)
        self.trust_count[k] += np.bincount(group, minlength=N_GROUPS)
        self.role_count[k] += np.bincount(role, minlength=len(ROLE_NAMES))
        self.observations[k] += delta.size
        self.cooperative_observations[k] += int(delta.sum())

    def add_rewards(self, time_s: float, lam: np.ndarray, r_self: np.ndarray, r_coop: np.ndarray,
                    r_total: np.ndarray) -> None:
        """λ and the rewards of Eqs 7-13 of the CAVs of one decision step."""
        k = self._interval(time_s)
        if k < 0 or not lam.size:
            return
        lam_sum, total_sum = float(lam.sum()), float(r_total.sum())
        self.lambda_sum[k] += lam_sum
        self.reward_sum[k] += total_sum
        self.agent_steps[k] += lam.size
        self.sums["lambda"] += lam_sum
        self.sums["self"] += float(r_self.sum())
        self.sums["coop"] += float(r_coop.sum())
        self.sums["total"] += total_sum
        self.total_agent_steps += lam.size

    def add_games(self, time_s: float, n_games: int, n_cooperative_games: int, n_trust_typed_games: int = 0,
                  n_trust_changed_games: int = 0) -> None:
        """The games of one step: played, cooperative, typed by trust and of those changed by it
        (`control.base.Actions`; docs/decisions/trust_changed_games.md)."""
        k = self._interval(time_s)
        if k >= 0 and n_games:
            self.games[k] += n_games
            self.cooperative_games[k] += n_cooperative_games
            self.trust_typed_games[k] += n_trust_typed_games
            self.trust_changed_games[k] += n_trust_changed_games

    def trust_changed_totals(self) -> dict[str, float]:
        """The episode row's games typed by trust, those trust changed and their share, over the collection window
        (NaN share without a trust-typed game: a method whose games read no trust, or no game)."""
        typed, changed = int(self.trust_typed_games.sum()), int(self.trust_changed_games.sum())
        return {"n_trust_typed_games": typed, "n_trust_changed_games": changed,
                "trust_changed_games_share": changed / typed if typed else float("nan")}

    def episode_means(self) -> dict[str, float]:
        """The episode row's trust columns: mean λ and rewards over every CAV decision step of the collection window
        (NaN without CAVs), and its trust-changed games (`trust_changed_totals`)."""
        n = self.total_agent_steps
        nan = float("nan")
        return {
            "mean_lambda": self.sums["lambda"] / n if n else nan,
            "mean_reward_self": self.sums["self"] / n if n else nan,
            "mean_reward_coop": self.sums["coop"] / n if n else nan,
            "mean_reward_total": self.sums["total"] / n if n else nan,
            **self.trust_changed_totals(),
        }

    def interval_columns(self) -> dict[str, np.ndarray]:
        """Columns of the `trust` table (docs/decisions/trust_integration.md), one row per interval."""
        begin = self.warmup_s + self.interval_s * np.arange(self.n)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_trust = self.trust_sum / self.trust_count
        share = lambda num, den: np.where(den > 0, num / np.maximum(den, 1), np.nan)  # noqa: E731
        columns = {
            "begin_s": begin,
            "end_s": np.minimum(begin + self.interval_s, self.end_s),
            "mean_trust_cooperative": mean_trust[:, 0],
            "mean_trust_normal": mean_trust[:, 1],
            "mean_trust_aggressive": mean_trust[:, 2],
            "mean_trust_cav": mean_trust[:, 3],
            "n_trust_cooperative": self.trust_count[:, 0],
            "n_trust_normal": self.trust_count[:, 1],
            "n_trust_aggressive": self.trust_count[:, 2],
            "n_trust_cav": self.trust_count[:, 3],
            "n_observations": self.observations,
            "cooperative_observation_share": share(self.cooperative_observations, self.observations),
        }
        for r, name in enumerate(ROLE_NAMES):
            columns[f"n_obs_{name}"] = self.role_count[:, r]
        columns.update({
            "n_games": self.games,
            "n_cooperative_games": self.cooperative_games,
            "cooperative_game_share": share(self.cooperative_games, self.games),
            "n_trust_typed_games": self.trust_typed_games,
            "n_trust_changed_games": self.trust_changed_games,
            "trust_changed_games_share": share(self.trust_changed_games, self.trust_typed_games),
            "mean_lambda": share(self.lambda_sum, self.agent_steps),
            "mean_reward_total": share(self.reward_sum, self.agent_steps),
        })
        deceptive = [DECEPTIVE_BEFORE, DECEPTIVE_AFTER]
        sums, counts = self.trust_sum[:, deceptive], self.trust_count[:, deceptive]
        with np.errstate(invalid="ignore", divide="ignore"):
            columns.update({
                "mean_trust_deceptive": sums.sum(axis=1) / counts.sum(axis=1),
                "n_trust_deceptive": counts.sum(axis=1),
                "mean_trust_deceptive_before": mean_trust[:, DECEPTIVE_BEFORE],
                "n_trust_deceptive_before": counts[:, 0],
                "mean_trust_deceptive_after": mean_trust[:, DECEPTIVE_AFTER],
                "n_trust_deceptive_after": counts[:, 1],
            })
        return columns
