"""`human`: CAVs drive exactly as the human driver model does (the 0 % reference)."""

from __future__ import annotations

import numpy as np

from trustmarl_cli.control.base import Actions, TrafficState
from trustmarl_cli.control.params import EpisodeParams


class HumanController:
    """CAVs get the nominal Table 2 IDM/MOBIL driver and yield like a 'normal' human."""

    def reset(self, seed: int, params: EpisodeParams) -> None:
        pass

    def act(self, state: TrafficState, cav_index: np.ndarray) -> Actions:
        return Actions(accel=state.human.accel_override[cav_index], lateral=state.human.lateral[cav_index])
