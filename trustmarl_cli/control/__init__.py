"""Controllers: one per method, looked up by name in the registry."""

from trustmarl_cli.control.registry import available_methods, build_controller

__all__ = ["available_methods", "build_controller"]
