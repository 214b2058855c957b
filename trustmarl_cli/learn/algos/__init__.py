"""The four learners and `build_learner`, the one place that maps an algorithm name to a class."""

from __future__ import annotations

from trustmarl_cli.learn.algos.base import Learner
from trustmarl_cli.learn.algos.maa2c import MAA2C
from trustmarl_cli.learn.algos.maddpg import MADDPG
from trustmarl_cli.learn.algos.mappo import MAPPO
from trustmarl_cli.learn.algos.masac import MASAC
from trustmarl_cli.learn.config import LearnerConfig, ObservationLayout

ALGORITHMS: dict[str, type[Learner]] = {cls.algorithm: cls for cls in (MASAC, MADDPG, MAPPO, MAA2C)}


def build_learner(algo_name: str, layout: ObservationLayout, config: LearnerConfig | None = None,
                  seed: int = 0) -> Learner:
    """A fresh learner; ValueError naming the algorithm when it is unknown."""
    try:
        cls = ALGORITHMS[algo_name]
    except KeyError:
        raise ValueError(f"unknown algorithm '{algo_name}' (known: {', '.join(ALGORITHMS)})") from None
    return cls(layout, config or LearnerConfig(), seed)


__all__ = ["ALGORITHMS", "Learner", "build_learner"]
