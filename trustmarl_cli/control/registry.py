"""Method name -> controller factory."""

from __future__ import annotations

from collections.abc import Callable

from trustmarl_cli.errors import UnknownMethodError


def _factories() -> dict[str, Callable[[], object]]:
    # Imported lazily so that listing methods never builds a controller.
    from trustmarl_cli.control.game_theory import GameTheoryController
    from trustmarl_cli.control.human import HumanController
    from trustmarl_cli.control.rule_based import RuleBasedController
    from trustmarl_cli.control.trust_sensitive import TrustSensitiveController

    return {
        "game-theory": GameTheoryController,
        "human": HumanController,
        "rule-based": RuleBasedController,
        "trust-sensitive-hv": TrustSensitiveController,
    }


def available_methods() -> list[str]:
    return sorted(_factories())


def build_controller(method: str):
    factories = _factories()
    if method not in factories:
        raise UnknownMethodError(f"methods: unknown method {method!r}; known: {', '.join(sorted(factories))}")
    return factories[method]()
