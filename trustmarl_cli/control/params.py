"""The parameters of one episode, read from its scenario once and shared by the stepper and the controller.

`EpisodeParams.for_scenario(scenario)` is the only place that turns a `ScenarioSpec` into the
trust model (Table 2: T_ij(0), α̂, τ and the scan range d_s; Eqs 12-13, 17-19; the update rule, Eq 17 or
the asymmetric one of docs/decisions/robust_trust.md) and the lane-change
games' setup (Section 4.3: the γ weights of Table 2, Eq 20; the conflict margins of the scenario).
`run_episode` builds it once per episode and hands the same object to the controller
(`Controller.reset(seed, params)`) and to the stepper (`OpenEpisode(..., params=params)`); the
learners' environment (`train/env.py`) does the same per episode. Nothing else derives these values
from the scenario, and no module keeps a copy of them (docs/decisions.md, 'Episode parameters built once').

It lives in control/ because the controllers need it and control/ may not import episode/; the
stepper in episode/ imports it from here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from trustmarl_cli.game.params import GameParams
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.trust.params import TrustParams

# Below the 1.5 m/s^2 that SUMO allows every vType (Table 2 b): a CAV braking at b to a stop beside a merger
# stuck at the lane end was rear-ended by IDM followers that could brake no harder. SUMO's safe speed
# (speedMode 27, sim/session.py) still brakes harder where the real leader asks for it.
CAV_MAX_DECEL = 1.0  # strongest braking a CAV commands to open or keep a gap [m/s^2]
CONTROL_ZONE_M = 300.0  # ramp CAVs this far before the acceleration lane start playing (rule-based's zone) [m]


@dataclass(frozen=True)
class GameSetup:
    """What the lane-change games (Section 4.3, control/lane_change_games.py) read besides the trust model.

    The scan range the games see partners in is `params.scan_range_m`, fed from the trust model's d_s
    by `EpisodeParams.for_scenario` (one source: `scenario.cav_scan_range_m`, Table 2).
    """

    params: GameParams
    control_zone_m: float = CONTROL_ZONE_M
    max_decel_mps2: float = CAV_MAX_DECEL
    lane_end_gap_acceptance: bool = False  # `at_lane_end` egos fall back to gap acceptance (trust_game.md §10)
    # Solve each step's trust-typed games a second time without trust, to count those trust changed (`GameCounts`,
    # docs/decisions/trust_changed_games.md); it decides nothing, and tests turn it off to show that.
    count_trust_changes: bool = True


@dataclass(frozen=True)
class EpisodeParams:
    """Everything several consumers of one episode read from its scenario (built by `for_scenario` only).

    - `trust`: Table 2's trust model (T_ij(0), α̂ of Eq 17, τ of Eqs 13 and 19, d_s of Eq 12) and the
      reward parameters of Eqs 8-11; the stepper's trust observer and rewards, the controllers' trust
      fallbacks and the game solver's τ and neutral trust T(0) all read it here.
    - `game`: the games' weights (γ of Eq 20, Table 2), coefficients and the scenario's margins.
    - `scenario`: the spec itself, for what a single consumer reads (decision intervals, δ thresholds).
    """

    scenario: ScenarioSpec
    trust: TrustParams
    game: GameSetup

    def __post_init__(self) -> None:
        if self.game.params.scan_range_m != self.trust.scan_range_m:
            raise ValueError(f"EpisodeParams: the games' scan range {self.game.params.scan_range_m:g} m is not "
                             f"the trust model's d_s {self.trust.scan_range_m:g} m")

    @property
    def scan_range_m(self) -> float:
        """d_s, the CAVs' scan (communication) range (Table 2) [m]."""
        return self.trust.scan_range_m

    @staticmethod
    def for_scenario(scenario: ScenarioSpec) -> EpisodeParams:
        """The scenario's parameters: Table 2 values unless the spec overrides them."""
        spec = scenario.trust
        # the asymmetric update's rates only when it is selected: TrustParams keeps its own otherwise, unread
        rates = {} if spec.asymmetric is None else {"alpha_up": spec.asymmetric.alpha_up,
                                                    "alpha_down": spec.asymmetric.alpha_down}
        trust = TrustParams(initial_trust=spec.initial_trust, alpha_hat=spec.alpha_hat, tau=spec.tau,
                            scan_range_m=scenario.cav_scan_range_m,
                            uniform_cooperation_factor=spec.uniform_cooperation_factor, update=spec.update,
                            sharing=spec.sharing, **rates)
        game = replace(GameParams(), accepted_time_gap_s=scenario.pet_conflict_s, min_ttc_s=scenario.ttc_conflict_s,
                       decel_mps2=CAV_MAX_DECEL, scan_range_m=trust.scan_range_m)
        return EpisodeParams(scenario, trust, GameSetup(game, lane_end_gap_acceptance=scenario.lane_end_gap_acceptance))
