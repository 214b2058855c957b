"""Method name -> controller factory."""

from __future__ import annotations

from collections.abc import Callable

from trustmarl_cli.errors import UnknownMethodError


LEARNED = ("marl", "marl-gt", "noncoop-marl", "trust-marl")  # control/learned.py: a checkpoint drives them


def _factories() -> dict[str, Callable[..., object]]:
    # Imported lazily so that listing methods never builds a controller (nor imports torch).
    from functools import partial

    from trustmarl_cli.control.game_theory import GameTheoryController
    from trustmarl_cli.control.human import HumanController
    from trustmarl_cli.control.learned import LearnedController
    from trustmarl_cli.control.rule_based import RuleBasedController
    from trustmarl_cli.control.trust_sensitive import TrustSensitiveController

    factories: dict[str, Callable[..., object]] = {
        "game-theory": GameTheoryController,
        "human": HumanController,
        "rule-based": RuleBasedController,
        "trust-sensitive-hv": TrustSensitiveController,
    }
    factories.update({name: partial(LearnedController, name) for name in LEARNED})
    return factories


def available_methods() -> list[str]:
    return sorted(_factories())


def is_learned(method: str) -> bool:
    return method in LEARNED


def build_controller(method: str, policy=None):
    """The controller of a method; learned methods take their checkpoint (`spec.PolicyRef`)."""
    factories = _factories()
    if method not in factories:
        raise UnknownMethodError(f"methods: unknown method {method!r}; known: {', '.join(sorted(factories))}")
    return factories[method](policy) if is_learned(method) else factories[method]()
