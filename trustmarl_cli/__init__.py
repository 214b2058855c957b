"""Trust-MARL experiment orchestration on SUMO."""

__version__ = "0.2.0"
