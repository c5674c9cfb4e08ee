"""Catadioptric camera models, calibration and warps (docs/CONVENTIONS.md)."""
