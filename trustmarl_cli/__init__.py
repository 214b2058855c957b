"""Trust-MARL experiment orchestration on SUMO."""

__version__ = "0.6.0"
