"""Metric maps (thesis 8.3-8.5): occupancy and semantic grids, Monte Carlo localisation, exports."""
