"""Fuzzy preference structures (thesis ch. 3): preference, conflict and ignorance, rejection."""
