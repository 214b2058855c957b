"""Stateful observers of a running episode: trust from observed interactions (Eqs 17-18)."""
