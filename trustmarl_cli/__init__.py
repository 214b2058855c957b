"""Trust-MARL experiment orchestration on SUMO."""

__version__ = "0.4.4"
