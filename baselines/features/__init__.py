"""Engineered image features shared by the classical baselines (thesis ch. 4-6)."""
