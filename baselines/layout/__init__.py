"""Classical surface-layout baseline (thesis ch. 5)."""
