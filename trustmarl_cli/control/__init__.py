"""Controllers: one per method, looked up by name in the registry."""

from trustmarl_cli.control.registry import LEARNED, available_methods, build_controller, is_learned

__all__ = ["LEARNED", "available_methods", "build_controller", "is_learned"]
