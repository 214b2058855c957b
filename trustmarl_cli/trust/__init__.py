"""Dynamic trust (Section 4.2, Eqs 17-18, and a robust update beside Eq 17) and trust-shaped rewards (Section 3.2, Eqs 7-13).

Everything here is pure and vectorized: vehicles are integer slots, pairs (i, j)
are two index arrays, and no function loops over vehicles or pairs. The only
state is `PairMemory`, a dense slot-by-slot table of remembered trust values.
Choices the paper leaves open are argued in docs/decisions/trust_game.md.
"""

from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import (
    comfort_reward,
    cooperation_factor,
    cooperative_reward,
    efficiency_reward,
    mean_neighbour_trust,
    safety_reward,
    self_reward,
    total_reward,
    trust_for_cooperation_factor,
)
from trustmarl_cli.trust.evidence import (
    delta_close_follower,
    delta_cut_in,
    delta_leader_brake,
    delta_target_follower,
    free_road_speed_mps,
    kept_plan,
)
from trustmarl_cli.trust.update import (
    PairMemory,
    TrustView,
    next_trust,
    observe_interactions,
    pairs_in_scan_range,
    update_trust,
    update_trust_asymmetric,
)

__all__ = [
    "PairMemory",
    "TrustParams",
    "comfort_reward",
    "cooperation_factor",
    "cooperative_reward",
    "TrustView",
    "delta_close_follower",
    "delta_cut_in",
    "delta_leader_brake",
    "delta_target_follower",
    "free_road_speed_mps",
    "kept_plan",
    "efficiency_reward",
    "mean_neighbour_trust",
    "next_trust",
    "observe_interactions",
    "pairs_in_scan_range",
    "safety_reward",
    "self_reward",
    "total_reward",
    "trust_for_cooperation_factor",
    "update_trust",
    "update_trust_asymmetric",
]
