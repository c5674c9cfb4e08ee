"""Fuzzy preference structures of the classical free-space classifiers (thesis ch. 3)."""
